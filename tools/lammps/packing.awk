# Writes a LAMMPS data file (atom_style sphere) of beltsim's starting lattice: n discs with
# diameters uniform in [0.5, 1.5] <d> on rows of pitch 1.5 <d> above the belt (y = 0), each
# jittered inside its cell, as beltsim's setup does. Variables: n, width (L in <d>), seed.
# The density column is a placeholder: scene.in sets the masses.
BEGIN {
  srand(seed)
  d = 1.0e-3; L = width * d; pitch = 1.5 * d
  cols = int(L / pitch); cell = L / cols; rows = int((n + cols - 1) / cols)
  top = (rows + 1) * pitch; if (top < 40 * d) top = 40 * d
  printf "beltsim paper scene: %d discs, L = %g <d>\n\n%d atoms\n1 atom types\n\n", n, width, n
  printf "0 %.10g xlo xhi\n%.10g %.10g ylo yhi\n%.10g %.10g zlo zhi\n\n", L, -d, top, -d / 2, d / 2
  printf "Atoms # sphere\n\n"
  for (k = 0; k < n; k++) {
    dk = (0.5 + rand()) * d
    jx = 0.5 * ((cell < pitch ? cell : pitch) - dk); if (jx < 0) jx = 0
    jy = 0.5 * (pitch - dk); if (jy < 0) jy = 0
    x = (k % cols + 0.5) * cell + (2 * rand() - 1) * jx
    y = (int(k / cols) + 0.5) * pitch + (2 * rand() - 1) * jy
    printf "%d 1 %.10g 1.0 %.10g %.10g 0.0\n", k + 1, dk, x, y
  }
}
