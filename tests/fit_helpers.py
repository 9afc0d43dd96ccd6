"""What a test of one fit can assert of its intervals."""

Z_95, Z_999 = 1.960, 3.291  # two-sided normal quantiles (their ratio is below the t ratio: stricter)


def holds(low: float, high: float, true: float) -> bool:
    """The truth within the 99.9 % interval of the estimate whose 95 % interval is [low, high].
    A 95 % interval misses the truth on one record in twenty, and a test's record is one draw
    (its noise seed; over ROS, when the setpoints reached the controller; the last bits of the
    machine's floating point): asserted on one record it fails one run in twenty by design.
    How often the 95 % intervals hold over many seeds is the benchmark's `fit_coverage`."""
    mid, half = (low + high) / 2, (high - low) / 2
    return abs(true - mid) <= Z_999 / Z_95 * half
