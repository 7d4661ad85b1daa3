//! The numeric kernels of the forecast stage: the contracted product `y = x · Bmat`, the
//! back-transform from angles to positions, the model's rollout over the horizon and the pose
//! interpolation. Free functions without state; the fast ones are compiled for AVX2 + FMA as
//! well as the baseline (`multiversion`) and all allocate nothing except [`transpose_pad`].

use super::NO_POSE;
use crate::phase::AngleWindow;
use crate::skeleton::{Lengths, NUM_CHANNELS, NUM_JOINTS, PARENT, Pose};

#[inline]
pub(super) fn lerp_pose(a: &Pose, b: &Pose, t: f64, out: &mut Pose) {
    for ((o, pa), pb) in out.iter_mut().zip(a).zip(b) {
        for v in 0..3 {
            o[v] = pa[v] + t * (pb[v] - pa[v]);
        }
    }
}

/// `y[q] = Σ_p x[p] · b[p + 30 q]` (Lock's `ctprod(X, B, 2)` for one frame). `b` must hold
/// 900 values; missing columns leave `y` entries at 0.
///
/// # Allocation
/// None; 900 multiply-adds.
#[inline]
pub fn contract(x: &[f64], b: &[f64], y: &mut [f64; NUM_CHANNELS]) {
    *y = [0.0; NUM_CHANNELS];
    for (yq, col) in y.iter_mut().zip(b.chunks_exact(NUM_CHANNELS)) {
        let mut s = 0.0;
        for (xp, bp) in x.iter().zip(col) {
            s += xp * bp;
        }
        *yq = s;
    }
}

/// Row stride of [`transpose_pad`]'s layout.
pub const BT_STRIDE: usize = 32;

/// `Bmat` (column-major f64, `b[p + 30 q]`) → row-major f32 with rows padded to 32:
/// `bt[p · 32 + q] = b[p + 30 q]`, the layout [`contract_t32`] streams through. Allocates.
pub fn transpose_pad(b: &[f64]) -> Vec<f32> {
    let mut bt = vec![0.0f32; NUM_CHANNELS * BT_STRIDE];
    for p in 0..NUM_CHANNELS {
        for q in 0..NUM_CHANNELS {
            if let (Some(d), Some(v)) = (bt.get_mut(p * BT_STRIDE + q), b.get(p + NUM_CHANNELS * q)) {
                *d = *v as f32;
            }
        }
    }
    bt
}

/// The contracted product of the hot path: `y = x · Bmat` with `Bmat` in the
/// [`transpose_pad`] layout, accumulated in f32 as 30 axpy's over 32-wide rows (no dependency
/// chain, vectorised). The inputs are f32 on the wire already; against the f64 [`contract`]
/// the result differs by < 1e-5 rad (tested).
///
/// `y` is padded to 32 lanes (the last two are 0).
///
/// # Allocation
/// None; 960 multiply-adds.
/// Compiled twice: for AVX2 + FMA (chosen at run time when the CPU has them: 8-lane fused
/// multiply-adds) and for the baseline target.
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
pub fn contract_t32(x: &[f64], bt: &[f32], y: &mut [f32; BT_STRIDE]) {
    // Fused multiply-adds only where the CPU has them (elsewhere `mul_add` is a library call).
    contract_t32_body(x, bt, y, multiversion::target::target_cfg_f!(target_feature = "fma"));
}

/// The body of [`contract_t32`], inlined into each compiled version of its callers.
#[inline(always)]
fn contract_t32_body(x: &[f64], bt: &[f32], y: &mut [f32; BT_STRIDE], fused: bool) {
    // Two accumulator sets (even and odd rows): eight independent multiply-add chains, so
    // the loop is bound by throughput rather than by the multiply-add latency.
    let mut acc = [0.0f32; BT_STRIDE];
    let mut acc2 = [0.0f32; BT_STRIDE];
    let mut rows = x.iter().zip(bt.chunks_exact(BT_STRIDE));
    while let Some((xp, row)) = rows.next() {
        let xp = *xp as f32;
        for (a, b) in acc.iter_mut().zip(row) {
            *a = if fused { xp.mul_add(*b, *a) } else { *a + xp * b };
        }
        if let Some((xq, row)) = rows.next() {
            let xq = *xq as f32;
            for (a, b) in acc2.iter_mut().zip(row) {
                *a = if fused { xq.mul_add(*b, *a) } else { *a + xq * b };
            }
        }
    }
    for ((o, a), b) in y.iter_mut().zip(&acc).zip(&acc2) {
        *o = a + b;
    }
}

/// Cosines of 32 f32 lanes at once: the same reduction and polynomial as [`fast_cos`] in f32,
/// written branch- and call-free (rounding by the 1.5·2²³ trick) so it vectorises;
/// |error| < 1e-6 for |x| < 100 (tested).
#[inline]
pub fn cos_lanes(y: &[f32; BT_STRIDE], out: &mut [f32; BT_STRIDE]) {
    use std::f32::consts::{FRAC_PI_2, TAU};
    const MAGIC: f32 = 12_582_912.0;
    for (o, &x) in out.iter_mut().zip(y) {
        let k = (x * (1.0 / TAU) + MAGIC) - MAGIC;
        let r = x - k * TAU;
        let u = r.abs() - FRAC_PI_2;
        let u2 = u * u;
        let p = 1.0 / 6_227_020_800.0;
        let p = -1.0 / 39_916_800.0 + u2 * p;
        let p = 1.0 / 362_880.0 + u2 * p;
        let p = -1.0 / 5_040.0 + u2 * p;
        let p = 1.0 / 120.0 + u2 * p;
        let p = -1.0 / 6.0 + u2 * p;
        let p = 1.0 + u2 * p;
        *o = -(u * p);
    }
}

/// Flattened f64 angles → the padded f32 lanes [`back_transform_flat`] takes.
#[inline]
pub fn to_lanes(x: &[f64], out: &mut [f32; BT_STRIDE]) {
    *out = [0.0; BT_STRIDE];
    for (d, s) in out.iter_mut().zip(x) {
        *d = *s as f32;
    }
}

/// cos(x) by range reduction to [−π, π] and the degree-15 Taylor polynomial of sin around
/// π/2 (`cos t = −sin(|t| − π/2)`); |error| < 1e-11 (tested against `f64::cos`). About four
/// times cheaper than the library call, which dominated the back-transform (30 cosines per
/// predicted step).
#[inline]
pub fn fast_cos(x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, TAU};
    // round half away from zero by truncation (a cast, not a library call)
    let k = x * (1.0 / TAU);
    let k = (k + if k >= 0.0 { 0.5 } else { -0.5 }) as i64 as f64;
    let r = x - TAU * k;
    let u = r.abs() - FRAC_PI_2;
    let u2 = u * u;
    let p = -1.0 / 1_307_674_368_000.0;
    let p = 1.0 / 6_227_020_800.0 + u2 * p;
    let p = -1.0 / 39_916_800.0 + u2 * p;
    let p = 1.0 / 362_880.0 + u2 * p;
    let p = -1.0 / 5_040.0 + u2 * p;
    let p = 1.0 / 120.0 + u2 * p;
    let p = -1.0 / 6.0 + u2 * p;
    let p = 1.0 + u2 * p;
    -(u * p)
}

/// [`crate::skeleton::from_angles`] / [`crate::skeleton::from_angles_normalized`] on flattened angles in
/// f32 lanes (`p = joint + 10 · axis`) with [`cos_lanes`]; the chain itself runs in f64. Same
/// results within a few µm per joint (tested).
///
/// # Allocation
/// None; 32 lane cosines. Compiled for AVX2 + FMA as well as the baseline, like
/// [`contract_t32`].
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
pub fn back_transform_flat(y: &[f32; BT_STRIDE], lengths: &Lengths, root: Option<[f64; 3]>, normalize: bool, out: &mut Pose) {
    back_transform_body(y, lengths, root, normalize, out);
}

/// The model's rollout, `k` steps: for step `i`, the contracted product of the window frame
/// `k − 1 − i` steps back with `Bmat` ([`contract_t32`]), back-transformed
/// ([`back_transform_flat`]) and shifted by `off`, into `poses[i + 1]`. One function so that
/// the run-time dispatch to AVX2 + FMA happens once per update, not twice per step, and the
/// two kernels inline into one loop. Returns false when the window is shorter than `k`.
///
/// # Allocation
/// None.
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
#[allow(clippy::too_many_arguments)]
pub(super) fn rollout(
    win: &AngleWindow,
    k: usize,
    bt: &[f32],
    lengths: &Lengths,
    root: Option<[f64; 3]>,
    normalize: bool,
    off: &[[f64; 3]; NUM_JOINTS],
    poses: &mut [Pose],
) -> bool {
    let fused = multiversion::target::target_cfg_f!(target_feature = "fma");
    let mut y = [0.0f32; BT_STRIDE];
    let mut pose = NO_POSE;
    for i in 0..k {
        let Some(x) = win.get(k - 1 - i) else { return false };
        contract_t32_body(x, bt, &mut y, fused);
        back_transform_body(&y, lengths, root, normalize, &mut pose);
        if let Some(p) = poses.get_mut(i + 1) {
            for ((pj, bj), oj) in p.iter_mut().zip(&pose).zip(off) {
                for v in 0..3 {
                    pj[v] = bj[v] + oj[v];
                }
            }
        }
    }
    true
}

/// The body of [`back_transform_flat`], inlined into each compiled version of its callers.
#[inline(always)]
fn back_transform_body(y: &[f32; BT_STRIDE], lengths: &Lengths, root: Option<[f64; 3]>, normalize: bool, out: &mut Pose) {
    let mut cs = [0.0f32; BT_STRIDE];
    cos_lanes(y, &mut cs);
    // Direction cosines per joint and axis (lane p = joint + 10 · axis), scaled by the segment
    // length — and by 1/|c| when normalising — in per-axis arrays (fixed sizes, constant
    // parents: the compiler unrolls both loops and drops every index check); only the chain
    // itself is sequential.
    const J: usize = NUM_JOINTS;
    const _: () = assert!(3 * J <= BT_STRIDE);
    let (mut px, mut py, mut pz) = ([0.0f64; J], [0.0f64; J], [0.0f64; J]);
    for j in 0..J {
        let c = [f64::from(cs[j]), f64::from(cs[j + J]), f64::from(cs[j + 2 * J])];
        let len = lengths[j];
        let scale = if normalize {
            let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            if n > 1e-12 && n.is_finite() { len / n } else { 0.0 }
        } else {
            len
        };
        px[j] = scale * c[0];
        py[j] = scale * c[1];
        pz[j] = scale * c[2];
    }
    if let Some(r) = root {
        [px[0], py[0], pz[0]] = r;
    }
    // parents come before their children (checked at compile time)
    const _: () = {
        let mut j = 0;
        while j < J {
            if let Some(p) = PARENT[j] {
                assert!(p < j);
            }
            j += 1;
        }
    };
    for j in 1..J {
        if let Some(p) = PARENT[j] {
            px[j] += px[p];
            py[j] += py[p];
            pz[j] += pz[p];
        }
    }
    for (j, o) in out.iter_mut().enumerate().take(J) {
        *o = [px[j], py[j], pz[j]];
    }
}
