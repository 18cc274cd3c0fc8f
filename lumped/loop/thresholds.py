"""The numbers the closed loop decides by (one place; the report lists them under ``thresholds``)."""

DEFAULT_ACCURACY = 0.002  # relative standard uncertainty of each reading (seed b: 0.2 %)
SELECT_MARGIN = 10.0  # score units (chi^2) a candidate must gain over the declared model
EXPLAINED_MIN = 0.97  # share of the excess residual (above noise) a winner that leaves more than noise must remove
NOISE_MIN = 1.2  # "well above the noise": normalised RMS above this, chi^2 tail probability below
P_UNEXPLAINED = 1e-3  # this, and chi^2/dof - 1 above 3 standard deviations (incl. the noise estimate's)
INSTRUMENT_VAR = 0.25  # relative variance of sigma^2 when the noise level is the nominal instrument accuracy
LOO_MAX = 12  # data sets up to this many points are scored by leave-one-out
DATA_NOISE_MIN = 12  # points per branch needed to estimate the noise from the data
AMBIGUOUS = 2.0  # score difference below which two candidates are called indistinguishable
TS_FLOOR = 0.05  # time series: percent errors refer to max(|measured|, 5 % of the series maximum)


def as_report() -> dict:
    """The ``thresholds`` entry of the report."""
    return {"select_margin": SELECT_MARGIN, "explained_min": EXPLAINED_MIN, "noise_min": NOISE_MIN,
            "instrument_noise_var": INSTRUMENT_VAR, "p_unexplained": P_UNEXPLAINED, "loo_max_points": LOO_MAX}
