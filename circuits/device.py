"""Device and read-path constants of the domain-wall MTJ synapse (paper section II, III).

One frozen dataclass, :class:`DeviceConstants`, holds every constant with its unit
in the field name; :data:`PAPER` is the preset with the paper's values. Derived
quantities that do not depend on training (C_max, C_min, C_parallel, di/dC in SI)
are properties here; quantities that need w_max (the eq. 3 scale, the eq. 8 gain)
take it as an argument and are wrapped by :class:`circuits.hardware.HardwareModel`.

The pulse widths are named by the keys of :data:`PULSE_WIDTHS_S` ("0.5ns", "5ns");
these keys are used everywhere (JSON outputs, streams) and live only here.

Unit conversion of di/dC (done once, in :meth:`DeviceConstants.di_dC_A_per_S`):
the paper prints di/dC = -2.1e5 uA*Ohm (0.5 ns) and 6e3 uA*Ohm (5 ns). Since
Ohm = 1/S, uA*Ohm = 1e-6 A/S, so di/dC = -0.21 A/S and +6e-3 A/S; eq. 1 then gives
i_write [A] = di/dC [A/S] * dC [S]. See docs/reference.md for the check against the
paper's "about +-400 uA" statement.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

from circuits.errors import InputError
from circuits.validate import check_real

#: w_max of the golden stream: the largest |w| of the 200-epoch paper-setup reference run
#: (docs/reference.md). Block defaults that depend on w_max (the eq. 8 gain, the
#: write-current scale) use it. A literal, so importing a block never reads a file;
#: tests/test_golden_constants.py checks it equals the committed golden stream's value,
#: and `make golden` regenerates that stream (update this literal when it changes).
W_MAX_GOLDEN = 21.54153507143805

#: Write-pulse widths of the paper (Fig. 7(b): 0.5 ns, Fig. 7(c): 5 ns), in seconds.
PULSE_WIDTHS_S = MappingProxyType({"0.5ns": 0.5e-9, "5ns": 5e-9})

#: 1 uA*Ohm expressed in A/S (= A*Ohm): the only unit conversion of di/dC.
UA_OHM_TO_A_PER_S = 1e-6

#: Boltzmann constant (J/K, exact SI) and the temperature ngspice simulates at by default (27 C):
#: thermal noise densities 4kTG of the read path.
BOLTZMANN_J_PER_K = 1.380649e-23
SIMULATION_TEMPERATURE_K = 300.15


def four_kt_J(temp_K: float = SIMULATION_TEMPERATURE_K) -> float:
    """4kT (J) at ``temp_K`` (K): the thermal noise density 4kTG of a conductance G, and 4kT gamma gm of a channel."""
    return 4 * BOLTZMANN_J_PER_K * temp_K


#: 4kT at 27 C (J), what the studies measured at that temperature use.
FOUR_KT_J = four_kt_J()
#: Elementary charge (C), exact in SI 2019.
ELEMENTARY_CHARGE_C = 1.602176634e-19


def pulse_key(key: str) -> str:
    """Validate a pulse-width key ("0.5ns" or "5ns")."""
    if key not in PULSE_WIDTHS_S:
        raise InputError(f"pulse width must be one of {', '.join(PULSE_WIDTHS_S)}; got {key!r}", "pulse")
    return key


@dataclass(frozen=True)
class DeviceConstants:
    """Constants of the synapse, crossbar read path and neuron (units in the names)."""

    RA_ohm_m2: float = 4.04e-12
    """MTJ resistance-area product (Ohm m^2)."""
    TMR: float = 1.20
    """Tunnelling magnetoresistance ratio, (R_AP - R_P)/R_P (120 % = 1.20)."""
    length_m: float = 500e-9
    """Device length (m)."""
    width_m: float = 50e-9
    """Device width (m)."""
    R_write_ohm: float = 100.0
    """Heavy-metal (Pt) write-path resistance (Ohm)."""
    di_dC_0p5ns_uA_ohm: float = -2.1e5
    """di_write/dC for 0.5 ns pulses, as printed in the paper (uA*Ohm)."""
    di_dC_5ns_uA_ohm: float = 6e3
    """di_write/dC for 5 ns pulses, as printed in the paper (uA*Ohm)."""
    V_source_V: float = 1e-3
    """Read voltage per unit input x_m (V)."""
    R_load_ohm: float = 1.0
    """Load resistance of the Fig. 3(a) neuron (Ohm)."""
    lambda_circuit: float = 6.0
    """Slope of the differential-pair tan-sigmoid (1/V)."""

    def __post_init__(self) -> None:
        for name in ("RA_ohm_m2", "length_m", "width_m", "R_write_ohm", "V_source_V",
                     "R_load_ohm", "lambda_circuit"):
            value = getattr(self, name)
            if not value > 0:
                raise InputError(f"device constant must be > 0, got {value!r}", name)
        if not self.TMR > 0:
            raise InputError(f"device constant must be > 0, got {self.TMR!r}", "TMR")

    @property
    def area_m2(self) -> float:
        """MTJ area (m^2)."""
        return self.length_m * self.width_m

    @property
    def C_max_S(self) -> float:
        """Parallel-state conductance 1/R_P = area/RA (S)."""
        return self.area_m2 / self.RA_ohm_m2

    @property
    def C_min_S(self) -> float:
        """Antiparallel-state conductance C_max/(1+TMR) (S)."""
        return self.C_max_S / (1.0 + self.TMR)

    @property
    def C_parallel_S(self) -> float:
        """Eq. 4: the parallel conductance (C_max + C_min)/2 (S)."""
        return 0.5 * (self.C_max_S + self.C_min_S)

    def conductance_from_magnetisation_S(self, m_avg):
        """Section II: C = (C_min + C_max)/2 + (C_min - C_max) m_avg/2 (S); m_avg in [-1, 1]."""
        return self.C_parallel_S + 0.5 * (self.C_min_S - self.C_max_S) * m_avg

    def di_dC_A_per_S(self, pulse: str) -> float:
        """Eq. 1 slope di_write/dC in SI (A/S = A*Ohm) for pulse "0.5ns" or "5ns"."""
        printed = {"0.5ns": self.di_dC_0p5ns_uA_ohm, "5ns": self.di_dC_5ns_uA_ohm}[pulse_key(pulse)]
        return printed * UA_OHM_TO_A_PER_S

    def t_pulse_s(self, pulse: str) -> float:
        """Pulse width (s) of a pulse key."""
        return PULSE_WIDTHS_S[pulse_key(pulse)]

    def edge_to_edge_current_A(self, pulse: str) -> float:
        """Eq. 1 write current that moves C from C_max to C_min (A): di/dC * (C_min - C_max)."""
        return self.di_dC_A_per_S(pulse) * (self.C_min_S - self.C_max_S)

    def conductance_scale_S(self, w_max: float) -> float:
        """Eq. 3 slope (C_max - C_min)/(2 w_max): siemens per unit weight."""
        check_w_max(w_max)
        return (self.C_max_S - self.C_min_S) / (2.0 * w_max)

    def gain_eq8(self, w_max: float, lam: float = 1.0) -> float:
        """Eq. 8 amplifier gain (dimensionless, V/V).

        The paper's gain 1/(V_source * scale * R_load * lambda_circuit) makes
        lambda_circuit * V_read = z, which is lambda * z only for lambda = 1 (the paper's
        value); for other lambda the gain is multiplied by lambda so that eq. 9 still
        returns y_n.
        """
        scale = self.conductance_scale_S(w_max)
        return lam / (self.V_source_V * scale * self.R_load_ohm * self.lambda_circuit)


def check_w_max(w_max: float) -> float:
    return check_real("w_max", w_max, 0.0, lo_open=True)


#: The paper's device (Dankar et al. 2019, sections II-III).
PAPER = DeviceConstants()
