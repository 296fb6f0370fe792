"""Results as pandas DataFrames (the optional ``tables`` extra: ``pip install 'dwcosim[tables]'``).

One conversion for every kind of result: rows of plain column names, the units kept in
``DataFrame.attrs["units"]`` (the CSV files put them in the headers instead: ``w_in [m]``).
"""

from __future__ import annotations

from typing import Mapping, Sequence


def pandas_module():
    """pandas, or an ImportError that says how to get it."""
    try:
        import pandas
    except ImportError:
        raise ImportError("results as DataFrames need pandas: pip install 'dwcosim[tables]' "
                          "(or pip install pandas)") from None
    return pandas


def dataframe(rows: Sequence[Mapping], units: Mapping[str, str] | None = None, index: str | None = None):
    """A DataFrame of ``rows`` (dicts of one shape); ``units``: column -> unit, kept in ``attrs``;
    ``index``: the column to index by."""
    pd = pandas_module()
    frame = pd.DataFrame(list(rows))
    if index is not None and index in frame:
        frame = frame.set_index(index)
    frame.attrs["units"] = {k: v for k, v in (units or {}).items() if v}
    return frame
