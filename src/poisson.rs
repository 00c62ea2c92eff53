//! Least-squares integration of a gradient field: solves `lap(u) = div(g)` with
//! Neumann borders exactly, by the discrete cosine transform (rustdct).
//!
//! Used by the Retinex decomposition (log-shading from classified gradients)
//! and by depth-from-normals. No iteration: one forward and one inverse 2-D DCT.

use rayon::prelude::*;
use rustdct::DctPlanner;

use crate::buffer::Plane;

/// The `u` (mean zero) whose forward differences best match `gx`, `gy` in the
/// least-squares sense. `gx[x]` is `u[x+1] - u[x]` (ignored in the last column),
/// `gy[y]` is `u[y+1] - u[y]` with row 0 at the top (ignored in the last row).
#[must_use]
pub fn integrate_gradients(gx: &Plane, gy: &Plane) -> Plane {
    let (w, h) = (gx.width, gx.height);
    // Divergence with the adjoint of the forward difference (Neumann borders).
    let mut div = vec![0.0f64; w * h];
    div.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, d) in row.iter_mut().enumerate() {
            let i = y * w + x;
            let mut v = 0.0f64;
            if x + 1 < w {
                v += f64::from(gx.data[i]);
            }
            if x > 0 {
                v -= f64::from(gx.data[i - 1]);
            }
            if y + 1 < h {
                v += f64::from(gy.data[i]);
            }
            if y > 0 {
                v -= f64::from(gy.data[i - w]);
            }
            *d = v;
        }
    });
    solve_poisson_neumann(div, w, h)
}

/// Solves `lap(u) = f` (5-point Laplacian, Neumann borders) for `u` with mean zero.
#[must_use]
pub fn solve_poisson_neumann(mut f: Vec<f64>, w: usize, h: usize) -> Plane {
    if w * h <= 1 {
        return Plane::filled(w, h, 0.0);
    }
    let mut planner = DctPlanner::<f64>::new();
    dct_rows(&mut f, w, h, &mut planner, true);
    let mut t = transpose(&f, w, h);
    dct_rows(&mut t, h, w, &mut planner, true);
    // t is indexed [kx][ky] (rows = x frequencies).
    let cx: Vec<f64> = (0..w)
        .map(|k| 2.0 * (std::f64::consts::PI * k as f64 / w as f64).cos() - 2.0)
        .collect();
    let cy: Vec<f64> = (0..h)
        .map(|k| 2.0 * (std::f64::consts::PI * k as f64 / h as f64).cos() - 2.0)
        .collect();
    t.par_chunks_mut(h).enumerate().for_each(|(kx, row)| {
        for (ky, v) in row.iter_mut().enumerate() {
            let d = cx[kx] + cy[ky];
            *v = if kx == 0 && ky == 0 { 0.0 } else { *v / d };
        }
    });
    dct_rows(&mut t, h, w, &mut planner, false);
    let mut u = transpose(&t, h, w);
    dct_rows(&mut u, w, h, &mut planner, false);
    Plane {
        width: w,
        height: h,
        data: u.into_iter().map(|v| v as f32).collect(),
    }
}

/// DCT-II (forward) or scaled DCT-III (inverse) of every row of length `n`.
fn dct_rows(
    data: &mut [f64],
    n: usize,
    _rows: usize,
    planner: &mut DctPlanner<f64>,
    forward: bool,
) {
    if forward {
        let dct = planner.plan_dct2(n);
        data.par_chunks_mut(n).for_each(|row| dct.process_dct2(row));
    } else {
        let dct = planner.plan_dct3(n);
        let scale = 2.0 / n as f64;
        data.par_chunks_mut(n).for_each(|row| {
            dct.process_dct3(row);
            row.iter_mut().for_each(|v| *v *= scale);
        });
    }
}

fn transpose(src: &[f64], w: usize, h: usize) -> Vec<f64> {
    let mut out = vec![0.0; w * h];
    out.par_chunks_mut(h).enumerate().for_each(|(x, col)| {
        for (y, v) in col.iter_mut().enumerate() {
            *v = src[y * w + x];
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradients(u: &Plane) -> (Plane, Plane) {
        let (w, h) = (u.width, u.height);
        let mut gx = Plane::filled(w, h, 0.0);
        let mut gy = Plane::filled(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                if x + 1 < w {
                    gx.set(x, y, u.get(x + 1, y) - u.get(x, y));
                }
                if y + 1 < h {
                    gy.set(x, y, u.get(x, y + 1) - u.get(x, y));
                }
            }
        }
        (gx, gy)
    }

    #[test]
    fn recovers_a_field_from_its_gradients() {
        let (w, h) = (37, 23);
        let data: Vec<f32> = (0..w * h)
            .map(|i| ((i % w) as f32 * 0.3).sin() + ((i / w) as f32 * 0.2).cos() * 2.0)
            .collect();
        let u = Plane::from_vec(w, h, data).unwrap();
        let (gx, gy) = gradients(&u);
        let r = integrate_gradients(&gx, &gy);
        let mean = u.data.iter().sum::<f32>() / u.len() as f32;
        for (a, b) in u.data.iter().zip(&r.data) {
            assert!((a - mean - b).abs() < 1e-3, "{a} {b}");
        }
    }
}
