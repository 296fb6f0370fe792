"""Behavioural model of the domain-wall MTJ synapse (paper section II, eq. 1), vectorised.

A :class:`SynapseArray` holds the conductances of an array of devices (e.g. the 10 x 785
crossbar) and applies one write pulse per device per call. In the ``paper`` preset the
model is exactly eq. 1 with hard bounds::

    dC = i_write / (di/dC)(pulse),     C <- clip(C + dC, C_min, C_max)

so writing ``HardwareModel(w_max).i_write_A(dw, pulse)`` moves ``weights(w_max)`` by dw.

Non-ideal effects (each off in ``paper``; laws applied in this order to the nominal
step dC0 = i / (di/dC)_k of device k):

1. asymmetry a:         dC = dC0 (1 + a/2) if dC0 > 0 (potentiation, toward C_max),
                        dC0 (1 - a/2) otherwise; so (|dP| - |dD|) / mean = a.
2. edge nonlinearity nu (soft bounds, exponential law):
                        dC *= exp(-nu (u - 1/2)),  u = (C - C_min)/(C_max - C_min) for
                        potentiation, 1 - that for depression: u is how far the wall has
                        already travelled from the edge it moves away from. The factor is
                        1 at mid-range (the eq. 1 slope is kept there), e^(nu/2) leaving an
                        edge, e^(-nu/2) arriving at one. Evaluated at the state before the
                        pulse (one explicit step per pulse).
3. cycle-to-cycle noise s_c:  dC *= 1 + s_c xi,  xi ~ N(0, 1) fresh per device and pulse.
4. hard bounds:         C <- clip(C + dC, C_min_k, C_max_k).
5. notches N:           C <- nearest of N equally spaced levels C_min_k + j (C_max_k -
                        C_min_k)/(N - 1), j = 0..N-1 (the wall relaxes into the nearest
                        pinning site; a step smaller than half a level is lost).

Device-to-device spread (frozen at construction from ``seed``):
    (di/dC)_k = di/dC (1 + s_d xi_k),  (C_max - C_min)_k = (C_max - C_min)(1 + s_r xi'_k),
centred on C_parallel (the parallel conductance of eq. 4 stays the nominal one, as in a
real crossbar where it is a separate fixed device); xi clipped to +-3, factors >= 0.1.

Read noise s_n: ``read_S()`` returns C (1 + s_n xi), fresh xi per call; the state is
not disturbed.

Numerics: the state is stored as the offset D = C - C_parallel, so that weights
(D / scale) and their changes are exact to rounding of D, not of C (C ~ 4.5e-3 S while a
training step moves it by ~1e-7 S). ``conductance_S`` returns C_parallel + D (read-only
array; assign a whole array to set it).

Speed (paper preset, 10 x 785, this machine, 2 shared cores): see docs/synapse.md;
``write_into(i)`` without ``out`` allocates nothing.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

import numpy as np

from circuits.device import PAPER, DeviceConstants, pulse_key
from circuits.errors import InputError
from circuits.model_cards import models_dir

PRESETS_FILE = "dw_synapse_presets.toml"


@dataclass(frozen=True)
class SynapseDeviceConfig:
    """Non-ideal behaviour of the synapse; one named preset = one instance.

    All relative quantities are dimensionless fractions (0.05 = 5 %).
    """

    name: str
    """Preset name (key in models/dw_synapse_presets.toml)."""
    n_states: int | None = None
    """Number of stable wall positions (notches), >= 2, equally spaced in conductance
    from C_min to C_max inclusive; None = continuous."""
    edge_nonlinearity: float = 0.0
    """nu >= 0 (dimensionless): step factor exp(-nu (u - 1/2)), u in [0, 1] the distance
    travelled from the edge the step moves away from; 0 = linear (eq. 1)."""
    asymmetry: float = 0.0
    """a in (-2, 2): potentiation (dC > 0) steps x (1 + a/2), depression x (1 - a/2)."""
    cycle_noise_rel: float = 0.0
    """Cycle-to-cycle sigma of each step, relative to the step (Gaussian)."""
    d2d_didc_rel: float = 0.0
    """Device-to-device sigma of di/dC, relative (Gaussian, clipped at 3 sigma)."""
    d2d_range_rel: float = 0.0
    """Device-to-device sigma of (C_max - C_min), relative (Gaussian, clipped at 3 sigma)."""
    read_noise_rel: float = 0.0
    """Sigma of each read, relative to the conductance (Gaussian)."""
    description: str = ""
    """What the preset represents."""
    source: str = ""
    """Where its numbers come from (paper, measurement, or 'illustrative')."""

    def __post_init__(self) -> None:
        if self.n_states is not None:
            if isinstance(self.n_states, bool) or int(self.n_states) != self.n_states \
                    or self.n_states < 2:
                raise InputError(f"synapse preset {self.name!r}: n_states must be an integer "
                                 f">= 2 or None, got {self.n_states!r}")
        for name in ("edge_nonlinearity", "cycle_noise_rel", "d2d_didc_rel", "d2d_range_rel",
                     "read_noise_rel"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InputError(f"synapse preset {self.name!r}: {name} must be a finite "
                                 f"number >= 0, got {value!r}")
        if not (isinstance(self.asymmetry, (int, float)) and -2 < self.asymmetry < 2):
            raise InputError(f"synapse preset {self.name!r}: asymmetry must be in (-2, 2), "
                             f"got {self.asymmetry!r}")

    @property
    def is_ideal(self) -> bool:
        """True when every effect is off (the model is exactly eq. 1 with hard bounds)."""
        return (self.n_states is None and self.edge_nonlinearity == 0 and self.asymmetry == 0
                and self.cycle_noise_rel == 0 and self.d2d_didc_rel == 0
                and self.d2d_range_rel == 0 and self.read_noise_rel == 0)


_FIELDS = {f.name for f in fields(SynapseDeviceConfig)}


def parse_presets(data: dict, origin: str = "presets") -> dict[str, SynapseDeviceConfig]:
    """Presets from a parsed TOML mapping {name: {field: value}}."""
    out: dict[str, SynapseDeviceConfig] = {}
    for name, table in data.items():
        if not isinstance(table, dict):
            raise InputError(f"{origin}: preset {name!r} must be a table")
        unknown = set(table) - _FIELDS
        if unknown:
            raise InputError(f"{origin}: preset {name!r} has unknown field(s) "
                             f"{sorted(unknown)}; allowed: {sorted(_FIELDS - {'name'})}")
        if "name" in table and table["name"] != name:
            raise InputError(f"{origin}: preset {name!r} has a different name field")
        kwargs = {k: v for k, v in table.items() if k != "name"}
        out[name] = SynapseDeviceConfig(name=name, **kwargs)
    if "paper" not in out:
        raise InputError(f"{origin}: the 'paper' preset is missing")
    if not out["paper"].is_ideal:
        raise InputError(f"{origin}: the 'paper' preset must have every effect off")
    return out


@lru_cache(maxsize=4)
def _load(path: str) -> dict[str, SynapseDeviceConfig]:
    with open(path, "rb") as fh:
        return parse_presets(tomllib.load(fh), origin=path)


def presets_path() -> Path:
    return models_dir() / PRESETS_FILE


def load_presets(path: str | Path | None = None) -> dict[str, SynapseDeviceConfig]:
    """All presets, from models/dw_synapse_presets.toml (or ``path``), by name."""
    return dict(_load(str(path or presets_path())))


def get_preset(name: str) -> SynapseDeviceConfig:
    """One preset by name; InputError naming the allowed names otherwise."""
    presets = load_presets()
    if name not in presets:
        raise InputError(f"unknown synapse preset {name!r}; allowed: {sorted(presets)}")
    return presets[name]


def _spread(rng: np.random.Generator, shape, sigma: float) -> np.ndarray:
    """Frozen relative factors 1 + sigma xi, xi ~ N(0,1) clipped to +-3, factor >= 0.1."""
    xi = np.clip(rng.standard_normal(shape), -3.0, 3.0)
    return np.maximum(1.0 + sigma * xi, 0.1)


class SynapseArray:
    """An array of DW-MTJ synapses, one write pulse per device per call.

    Parameters
    ----------
    shape : int or tuple
        Array shape, e.g. (10, 785).
    config : SynapseDeviceConfig
        Device behaviour (``get_preset("paper")`` for the paper's).
    pulse : str
        Pulse-width key "0.5ns" or "5ns" (selects di/dC and t_pulse).
    device : DeviceConstants
        C_max, C_min, C_parallel, di/dC (default :data:`circuits.device.PAPER`).
    seed : int
        Seeds the device-to-device draws (at construction) and the cycle/read noise
        (in call order).
    conductance_S : array or float, optional
        Initial conductance (S), broadcast to ``shape``; default C_parallel (weight 0,
        eq. 3). Clipped to each device's range and snapped to a notch if notched.
    """

    def __init__(self, shape, config: SynapseDeviceConfig, pulse: str,
                 device: DeviceConstants = PAPER, seed: int = 0, conductance_S=None) -> None:
        if not isinstance(config, SynapseDeviceConfig):
            raise InputError(f"config must be a SynapseDeviceConfig, got {type(config).__name__}")
        self.config = config
        self.pulse = pulse_key(pulse)
        self.device = device
        self.shape = (int(shape),) if np.isscalar(shape) else tuple(int(s) for s in shape)
        self.t_pulse_s = device.t_pulse_s(self.pulse)
        self.C_parallel_S = device.C_parallel_S
        self._rng = np.random.default_rng(seed)
        half = 0.5 * (device.C_max_S - device.C_min_S)
        didc = device.di_dC_A_per_S(self.pulse)

        # per-device bounds as offsets from C_parallel (scalars when there is no spread)
        if config.d2d_range_rel > 0:
            half_k = half * np.minimum(_spread(self._rng, self.shape, config.d2d_range_rel),
                                       0.99 * self.C_parallel_S / half)
            self._lo, self._hi = -half_k, half_k
        else:
            self._lo, self._hi = -half, half
        if config.d2d_didc_rel > 0:
            self._didc = didc * _spread(self._rng, self.shape, config.d2d_didc_rel)
        else:
            self._didc = didc
        # multiplying by the reciprocal differs from i / (di/dC) by at most ~2 ulp
        self._inv_didc = 1.0 / self._didc
        self._ideal = config.is_ideal
        n = config.n_states
        self._level = None if n is None else (np.asarray(self._hi) - np.asarray(self._lo)) / (n - 1)

        self._D = self._snap(np.zeros(self.shape))  # state: C - C_parallel (S)
        self._tmp = np.empty(self.shape)
        if conductance_S is not None:
            self.conductance_S = conductance_S

    # -- state -------------------------------------------------------------------------
    @property
    def conductance_S(self) -> np.ndarray:
        """Present conductance (S), within [C_min_k, C_max_k]; a fresh read-only array."""
        c = self._D + self.C_parallel_S
        c.flags.writeable = False
        return c

    @conductance_S.setter
    def conductance_S(self, value) -> None:
        c = np.broadcast_to(np.asarray(value, dtype=float), self.shape)
        if not np.all(np.isfinite(c)):
            raise InputError("conductance_S must be finite")
        d = np.clip(c - self.C_parallel_S, self._lo, self._hi)
        self._D = self._snap(np.array(d, dtype=float))

    @property
    def C_min_S(self) -> np.ndarray | float:
        """Lower bound per device (S) (scalar when there is no range spread)."""
        return self.C_parallel_S + self._lo

    @property
    def C_max_S(self) -> np.ndarray | float:
        """Upper bound per device (S)."""
        return self.C_parallel_S + self._hi

    @property
    def di_dC_A_per_S(self) -> np.ndarray | float:
        """Eq. 1 slope per device (A/S) (scalar when there is no di/dC spread)."""
        return self._didc

    def set_weights(self, w, w_max: float) -> None:
        """Set the state from weights via eq. 3 (C = scale w + C_parallel), clipped/snapped."""
        scale = self.device.conductance_scale_S(w_max)
        d = np.broadcast_to(np.asarray(w, dtype=float) * scale, self.shape)
        self._D = self._snap(np.array(np.clip(d, self._lo, self._hi), dtype=float))

    def _snap(self, d: np.ndarray) -> np.ndarray:
        if self._level is None:
            return d
        j = np.clip(np.rint((d - self._lo) / self._level), 0, self.config.n_states - 1)
        return self._lo + j * self._level

    # -- write -------------------------------------------------------------------------
    def write(self, i_write_A) -> np.ndarray:
        """One pulse of width t_pulse per device with current ``i_write_A`` (A, broadcast to
        shape); returns the conductance change actually applied (S), a new array."""
        out = np.empty(self.shape)
        self.write_into(i_write_A, out)
        return out

    def write_into(self, i_write_A, out: np.ndarray | None = None) -> None:
        """As :meth:`write`, in place: the applied dC goes into ``out`` if given.

        With ``out=None`` and the paper preset, no array is allocated (three in-place
        ufuncs on the state)."""
        D = self._D
        if self._ideal:
            if out is not None:
                np.copyto(out, D)
            np.multiply(i_write_A, self._inv_didc, out=self._tmp)  # 1.8 us; divide is 5 us
            D += self._tmp
            np.clip(D, self._lo, self._hi, out=D)
            if out is not None:
                np.subtract(D, out, out=out)
            return
        cfg = self.config
        dC = np.multiply(i_write_A, self._inv_didc) * np.ones(self.shape)
        pos = dC > 0
        if cfg.asymmetry:
            dC *= np.where(pos, 1.0 + 0.5 * cfg.asymmetry, 1.0 - 0.5 * cfg.asymmetry)
        if cfg.edge_nonlinearity:
            s = (D - self._lo) / (self._hi - self._lo)
            u = np.where(pos, s, 1.0 - s)
            dC *= np.exp(-cfg.edge_nonlinearity * (u - 0.5))
        if cfg.cycle_noise_rel:
            dC *= 1.0 + cfg.cycle_noise_rel * self._rng.standard_normal(self.shape)
        new = self._snap(np.clip(D + dC, self._lo, self._hi))
        if out is not None:
            np.subtract(new, D, out=out)
        self._D = new

    # -- read --------------------------------------------------------------------------
    def read_S(self) -> np.ndarray:
        """Conductance as read (S): C (1 + s_n xi) with read noise, else C (new array)."""
        c = self._D + self.C_parallel_S
        if self.config.read_noise_rel:
            c *= 1.0 + self.config.read_noise_rel * self._rng.standard_normal(self.shape)
        return c

    def weights(self, w_max: float) -> np.ndarray:
        """Eq. 3 inverted on the stored state: (C - C_parallel) / scale(w_max)."""
        return self._D / self.device.conductance_scale_S(w_max)

    def __repr__(self) -> str:
        return (f"SynapseArray(shape={self.shape}, config={self.config.name!r}, "
                f"pulse={self.pulse!r})")
