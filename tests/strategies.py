"""Hypothesis strategies the fuzz tests share."""

from hypothesis import strategies as st

# MAVLink-shaped junk: any bytes, and frames that start like MAVLink 2 (0xFD) or 1 (0xFE)
# with any length byte and a short, arbitrary rest
mavlink_junk = st.one_of(
    st.binary(max_size=300),
    st.builds(lambda n, rest: bytes([0xFD, n]) + rest, st.integers(0, 255),
              st.binary(max_size=60)),
    st.builds(lambda n, rest: bytes([0xFE, n]) + rest, st.integers(0, 255),
              st.binary(max_size=60)))
