# Joint-space baseline (paper Appendix B): each human joint linearly rescaled from the operator's
# recorded range to the corresponding robot joint's range, joints paired in order of proximity to the palm.
method: joint
fingers:                    # robot finger: glove digit and its channels, base to tip, paired with the finger's joints
  index: {digit: index, channels: [mcp_spread, mcp_flex, pip_flex, dip_flex]}
  middle: {digit: middle, channels: [mcp_spread, mcp_flex, pip_flex, dip_flex]}
  ring: {digit: ring, channels: [mcp_spread, mcp_flex, pip_flex, dip_flex]}
  # The thumb's CMC spread swings it away from the index; the Allegro's first thumb joint at its lower
  # limit holds the thumb out to the side, so that pair runs in opposite directions.
  thumb: {digit: thumb, channels: [cmc_spread, cmc_flex, mcp_flex, ip_flex], reversed: [true, false, false, false]}
