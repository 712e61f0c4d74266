//! Patch matches across a view pair (thesis eq. 4.2): nearest neighbours of L2-normalised
//! descriptors of the foreground patches, and the mutual ones (best buddies).

use faer::Mat;
use semmap_onnx::PatchFeatures;

/// L2-normalised descriptors of the masked patches, as a matrix, with their patch indices.
pub(crate) fn normalized(f: &PatchFeatures, mask: &[bool]) -> (Mat<f32>, Vec<usize>) {
    let idx: Vec<usize> = (0..f.n()).filter(|&i| mask[i]).collect();
    let m = Mat::<f32>::from_fn(idx.len(), f.dim, |r, c| f.row(idx[r])[c]);
    let mut m = m;
    for r in 0..m.nrows() {
        let n = (0..m.ncols())
            .map(|c| m[(r, c)] * m[(r, c)])
            .sum::<f32>()
            .sqrt()
            .max(f32::MIN_POSITIVE);
        for c in 0..m.ncols() {
            m[(r, c)] /= n;
        }
    }
    (m, idx)
}

/// Nearest-neighbour matches between two images' foreground patches.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PatchMatches {
    /// (patch in A, patch in B, cosine similarity): j is i's best or i is j's best (eq. 4.2), each
    /// pair once.
    pub pairs: Vec<(usize, usize, f32)>,
    /// Best buddies: j is i's best and i is j's best.
    pub mutual: Vec<(usize, usize, f32)>,
}

pub fn match_patches(
    a: &PatchFeatures,
    b: &PatchFeatures,
    mask_a: &[bool],
    mask_b: &[bool],
) -> PatchMatches {
    let (ma, ia) = normalized(a, mask_a);
    let (mb, ib) = normalized(b, mask_b);
    if ia.is_empty() || ib.is_empty() {
        return PatchMatches::default();
    }
    let s = &ma * mb.transpose();
    let (best_row, best_col) = nearest_both_ways(&s);
    let mut out = PatchMatches::default();
    for (r, &c) in best_row.iter().enumerate() {
        let m = (ia[r], ib[c], s[(r, c)]);
        out.pairs.push(m);
        if best_col[c] == r {
            out.mutual.push(m);
        }
    }
    for (c, &r) in best_col.iter().enumerate() {
        if best_row[r] != c {
            out.pairs.push((ia[r], ib[c], s[(r, c)]));
        }
    }
    out
}

/// For a similarity matrix: each row's most similar column and each column's most similar row.
pub(crate) fn nearest_both_ways(s: &Mat<f32>) -> (Vec<usize>, Vec<usize>) {
    let best_row = (0..s.nrows())
        .map(|r| {
            (0..s.ncols())
                .max_by(|&x, &y| s[(r, x)].total_cmp(&s[(r, y)]))
                .unwrap_or(0)
        })
        .collect();
    let best_col = (0..s.ncols())
        .map(|c| {
            (0..s.nrows())
                .max_by(|&x, &y| s[(x, c)].total_cmp(&s[(y, c)]))
                .unwrap_or(0)
        })
        .collect();
    (best_row, best_col)
}
