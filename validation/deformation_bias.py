"""How much the finite-difference error at h = 1 biases the deformation D.

    python validation/deformation_bias.py      # prints the table (seconds)

``D_i`` (eq. 9) is an integral of ``|grad phi_i|^2`` over the interface, so at equal
cell shapes it scales with the interface's squared gradient. A 1D cell (two tanh
interfaces, ``lam = 1.5``, ``gamma = 0.055``) is relaxed to its equilibrium profile with
the spectral Laplacian and with the 5-point (here 3-point) finite-difference one at
``h = 1``, and ``int phi'^2`` is measured with spectral, central-difference and
forward-difference gradients. The ratios to the converged value are the bias of ``D``
that the grid alone gives, before any difference in the cells' shapes.
"""
import numpy as np

LAM, GAMMA = 1.5, 0.055


def relax(L=64.0, h=1.0, fd=False, time=2000.0, dt=0.05):
    n = int(round(L / h))
    x = np.arange(n) * h
    phi = 0.5 * (1 + np.tanh((12 - np.abs(x - L / 2)) / LAM))
    k = 2 * np.pi * np.fft.fftfreq(n, h)
    for _ in range(int(round(time / dt))):
        if fd:
            lap = (np.roll(phi, 1) + np.roll(phi, -1) - 2 * phi) / h ** 2
        else:
            lap = np.real(np.fft.ifft(-k ** 2 * np.fft.fft(phi)))
        phi += dt * (-(8 * GAMMA / LAM) * phi * (1 - phi) * (1 - 2 * phi) + 2 * GAMMA * LAM * lap)
    return phi, k, h


def grad2(phi, k, h, how):
    if how == "central":
        g = (np.roll(phi, -1) - np.roll(phi, 1)) / (2 * h)
    elif how == "forward":
        g = (np.roll(phi, -1) - phi) / h
    else:
        g = np.real(np.fft.ifft(1j * k * np.fft.fft(phi)))
    return float(np.sum(g * g) * h)


def main():
    fine = grad2(*relax(h=0.25, dt=0.005), "spectral")
    print("| dynamics (h = 1) | gradient in D | int phi'^2 / converged |")
    print("|---|---|---|")
    for fd in (False, True):
        phi, k, h = relax(fd=fd)
        for how in ("spectral", "central", "forward"):
            print(f"| {'finite differences' if fd else 'spectral'} | {how} | "
                  f"{grad2(phi, k, h, how) / fine:.3f} |")


if __name__ == "__main__":
    main()
