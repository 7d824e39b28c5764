# Transfer function for the Gray-Scott v field (docs/TF.md format).
range 0 0.45
entries 1024
point 0     0    0    0    0
point 0.06  0.05 0.10 0.40 0
point 0.12  0.10 0.35 0.90 0.04
point 0.22  0.20 0.85 0.80 0.18
point 0.30  0.95 0.85 0.20 0.45
point 0.45  1.00 0.25 0.10 0.90
