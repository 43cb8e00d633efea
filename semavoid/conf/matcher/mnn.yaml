# Brute-force mutual nearest neighbours of the descriptors (L2, or Hamming for binary ones): the paper's matcher.
name: mnn
# null: the plain cross-check (the paper's); r in (0, 1]: also Lowe's ratio test, in both directions
ratio: null
