# Brute-force mutual nearest neighbours of the descriptors (L2, or Hamming for binary ones): the paper's matcher.
name: mnn
