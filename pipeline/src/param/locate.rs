//! Point location in a UV triangulation: a uniform grid of triangle lists over the layout's bounds.
//! Hand-written: a bucket grid over a planar triangulation with exact barycentric tests is ~60 lines,
//! faster for this query (uniformly spread, equal-sized triangles) than a general R-tree.

use super::square::Uv;

pub struct UvLocator {
    uv: Vec<Uv>,
    faces: Vec<[u32; 3]>,
    min: Uv,
    cell: f64,
    n: usize,
    start: Vec<u32>,
    list: Vec<u32>,
}

/// Barycentric coordinates of `p` in the triangle `t` (any sign).
#[inline]
pub fn barycentric(t: [Uv; 3], p: Uv) -> [f64; 3] {
    let (x0, y0) = (t[0][0], t[0][1]);
    let (ax, ay) = (t[1][0] - x0, t[1][1] - y0);
    let (bx, by) = (t[2][0] - x0, t[2][1] - y0);
    let (px, py) = (p[0] - x0, p[1] - y0);
    let det = ax * by - ay * bx;
    let l1 = (px * by - py * bx) / det;
    let l2 = (ax * py - ay * px) / det;
    [1.0 - l1 - l2, l1, l2]
}

impl UvLocator {
    pub fn new(uv: &[Uv], faces: &[[u32; 3]]) -> Self {
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for p in uv {
            for i in 0..2 {
                min[i] = min[i].min(p[i]);
                max[i] = max[i].max(p[i]);
            }
        }
        let n = ((faces.len() as f64).sqrt().ceil() as usize).clamp(1, 2048);
        let cell = ((max[0] - min[0]).max(max[1] - min[1]) / n as f64).max(1e-300) * (1.0 + 1e-9);
        let key = |p: f64, m: f64| (((p - m) / cell) as usize).min(n - 1);
        let ranges: Vec<[usize; 4]> = faces
            .iter()
            .map(|f| {
                let t = f.map(|v| uv[v as usize]);
                let lo = [
                    t[0][0].min(t[1][0]).min(t[2][0]),
                    t[0][1].min(t[1][1]).min(t[2][1]),
                ];
                let hi = [
                    t[0][0].max(t[1][0]).max(t[2][0]),
                    t[0][1].max(t[1][1]).max(t[2][1]),
                ];
                [
                    key(lo[0], min[0]),
                    key(hi[0], min[0]),
                    key(lo[1], min[1]),
                    key(hi[1], min[1]),
                ]
            })
            .collect();
        let mut start = vec![0u32; n * n + 1];
        for r in &ranges {
            for y in r[2]..=r[3] {
                for x in r[0]..=r[1] {
                    start[y * n + x + 1] += 1;
                }
            }
        }
        for i in 0..n * n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; start[n * n] as usize];
        for (f, r) in ranges.iter().enumerate() {
            for y in r[2]..=r[3] {
                for x in r[0]..=r[1] {
                    list[fill[y * n + x] as usize] = f as u32;
                    fill[y * n + x] += 1;
                }
            }
        }
        UvLocator {
            uv: uv.to_vec(),
            faces: faces.to_vec(),
            min,
            cell,
            n,
            start,
            list,
        }
    }

    fn cell_of(&self, p: Uv) -> Option<(usize, usize)> {
        let fx = (p[0] - self.min[0]) / self.cell;
        let fy = (p[1] - self.min[1]) / self.cell;
        if !(fx >= -1e-9 && fy >= -1e-9 && fx < self.n as f64 + 1e-9 && fy < self.n as f64 + 1e-9) {
            return None;
        }
        Some((
            (fx.max(0.0) as usize).min(self.n - 1),
            (fy.max(0.0) as usize).min(self.n - 1),
        ))
    }

    /// The triangle containing `p` and `p`'s barycentric coordinates in it (clamped into the
    /// triangle within `1e-9`); `None` outside the layout.
    pub fn locate(&self, p: Uv) -> Option<(u32, [f64; 3])> {
        let (x, y) = self.cell_of(p)?;
        let c = y * self.n + x;
        let mut best: Option<(u32, [f64; 3], f64)> = None;
        for &f in &self.list[self.start[c] as usize..self.start[c + 1] as usize] {
            let t = self.faces[f as usize].map(|v| self.uv[v as usize]);
            let b = barycentric(t, p);
            let worst = b[0].min(b[1]).min(b[2]);
            if worst >= 0.0 {
                return Some((f, b));
            }
            if best.is_none_or(|(_, _, w)| worst > w) {
                best = Some((f, b, worst));
            }
        }
        let (f, b, worst) = best?;
        if worst < -1e-9 {
            return None;
        }
        let c = b.map(|x| x.max(0.0));
        let s = c[0] + c[1] + c[2];
        Some((f, c.map(|x| x / s)))
    }
}
