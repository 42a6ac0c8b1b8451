// Batched eigen-decomposition of real square matrices with Eigen's EigenSolver (see eigen.py).
// Built by setup.py as the extension swashlab.design.analysis._eigen_solver; eigen.py calls
// swashlab_eig through ctypes on the numpy buffers.
#include <Python.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

typedef long long ll;
typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, 64, 64> Square;

/* LAPACK dgebal's scaling (job 'S', LAPACK >= 3.5: 2-norms, factor 0.95): A <- D^-1 A D with D
   = diag(scale), powers of 2, so exact. Eigen's solver does not balance, and without it the
   eigenvectors of a badly scaled loop lose digits (tests/analysis/test_eigen.py). */
static void balance(Square& A, double* scale) {
  const ll n = A.rows();
  const double radix = 2.0, factor = 0.95;
  const double sfmin1 = std::numeric_limits<double>::min() / std::numeric_limits<double>::epsilon();
  const double sfmax1 = 1.0 / sfmin1, sfmin2 = sfmin1 * radix, sfmax2 = 1.0 / sfmin2;
  for (ll i = 0; i < n; ++i) scale[i] = 1.0;
  bool noconv = true;
  while (noconv) {
    noconv = false;
    for (ll i = 0; i < n; ++i) {
      double c = A.col(i).norm(), r = A.row(i).norm();
      double ca = A.col(i).cwiseAbs().maxCoeff(), ra = A.row(i).cwiseAbs().maxCoeff();
      if (c == 0.0 || r == 0.0) continue;
      if (!std::isfinite(c + r + ca + ra)) return;
      double g = r / radix, f = 1.0;
      const double s = c + r;
      while (c < g && std::max(f, std::max(c, ca)) < sfmax2 &&
             std::min(r, std::min(g, ra)) > sfmin2) {
        f *= radix; c *= radix; ca *= radix; r /= radix; g /= radix; ra /= radix;
      }
      g = c / radix;
      while (g >= r && std::max(r, ra) < sfmax2 &&
             std::min(std::min(f, c), std::min(g, ca)) > sfmin2) {
        f /= radix; c /= radix; g /= radix; ca /= radix; r *= radix; ra *= radix;
      }
      if (c + r >= factor * s) continue;
      if (f < 1.0 && scale[i] < 1.0 && f * scale[i] <= sfmin1) continue;
      if (f > 1.0 && scale[i] > 1.0 && scale[i] >= sfmax1 / f) continue;
      scale[i] *= f;
      noconv = true;
      A.row(i) *= 1.0 / f;
      A.col(i) *= f;
    }
  }
}

/* Eigenvalues lam (N, n) and unit-norm eigenvectors v (N, n, n; column k for lam_k), complex
   interleaved, of each real matrix a[s] (row-major, rows n apart, matrices `stride` doubles
   apart), in numpy's form: a conjugate pair's columns p ± jq, the member with Im lam > 0 first.
   Returns 0, 1 when a QR iteration did not converge, 2 for a non-finite entry, -1 for n outside
   1..64. */
extern "C" int swashlab_eig(ll N, ll n, const double* a, ll stride, double* lam, double* v) {
  if (n < 1 || n > 64) return -1;
  Square A(n, n);
  Eigen::EigenSolver<Square> solver(n);
  double scale[64];
  for (ll s = 0; s < N; ++s) {
    for (ll i = 0; i < n * n; ++i) {
      const double x = a[s * stride + i];
      if (!std::isfinite(x)) return 2;
      A.data()[i] = x;
    }
    balance(A, scale);
    solver.compute(A, true);
    if (solver.info() != Eigen::Success) return 1;
    const auto& values = solver.eigenvalues();
    const Square& P = solver.pseudoEigenvectors();  // of the balanced matrix: rows times scale
    double* L = lam + 2 * s * n;
    double* V = v + 2 * s * n * n;
    for (ll k = 0; k < n; ++k) {
      L[2 * k] = values[k].real();
      L[2 * k + 1] = values[k].imag();
    }
    for (ll k = 0; k < n; ++k) {
      if (values[k].imag() == 0.0 || k + 1 == n) {
        double sum = 0.0;
        for (ll i = 0; i < n; ++i) sum += (P(i, k) * scale[i]) * (P(i, k) * scale[i]);
        const double unit = 1.0 / std::sqrt(sum);
        for (ll i = 0; i < n; ++i) {
          V[2 * (i * n + k)] = P(i, k) * scale[i] * unit;
          V[2 * (i * n + k) + 1] = 0.0;
        }
        continue;
      }
      double sum = 0.0;
      for (ll i = 0; i < n; ++i) {
        const double re = P(i, k) * scale[i], im = P(i, k + 1) * scale[i];
        sum += re * re + im * im;
      }
      const double unit = 1.0 / std::sqrt(sum);
      const double sign = values[k].imag() > 0.0 ? 1.0 : -1.0;
      L[2 * k + 1] = sign * values[k].imag();
      L[2 * k + 3] = -L[2 * k + 1];
      for (ll i = 0; i < n; ++i) {
        const double re = P(i, k) * scale[i] * unit, im = sign * P(i, k + 1) * scale[i] * unit;
        V[2 * (i * n + k)] = re;
        V[2 * (i * n + k) + 1] = im;
        V[2 * (i * n + k + 1)] = re;
        V[2 * (i * n + k + 1) + 1] = -im;
      }
      ++k;
    }
  }
  return 0;
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_eigen_solver",
                                    "swashlab_eig (called through ctypes)", -1, nullptr};

PyMODINIT_FUNC PyInit__eigen_solver(void) { return PyModule_Create(&module); }
