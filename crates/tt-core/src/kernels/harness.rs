//! One harness for every kernel: each runs at every level this CPU supports (and Scalar) against its scalar
//! reference, over odd shapes (sizes that are not multiples of the vector widths, every remainder count, 1-element
//! edges). The SYRK kernel's own tests ([`super::syrk`]) do the same for the Gram tiles.

use half::f16;

use super::isa::Isa;
use super::{dot, gemm, last_product, rows, transpose};
use crate::block::{self, BlockRef};

/// A deterministic pseudo-random value in [-1, 1).
fn rnd(k: usize) -> f32 {
    let x = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn levels_are_ordered_and_the_active_one_runs() {
    let levels = Isa::levels();
    assert_eq!(levels[0], Isa::Scalar);
    assert!(levels.windows(2).all(|w| w[0] < w[1]));
    assert!(levels.iter().all(|l| l.runs()) && Isa::active().runs());
    assert_eq!(levels.last(), Some(&Isa::host()));
    if cfg!(feature = "force-scalar") {
        assert_eq!(Isa::active(), Isa::Scalar);
    } else {
        assert_eq!(Isa::active(), Isa::host());
    }
}

#[test]
fn small_gemm_gives_the_scalar_reference_bits_at_every_level() {
    let buf: Vec<f32> = (0..100_000).map(rnd).collect();
    // Every count of last rows (j mod 6: 1, 4, 5, 0, 1, 2, 3, 4, 5, 1), so every AVX2 tile height runs, and widths
    // around the 8-, 16- and 64-lane tiles.
    for (j, i_n) in
        [(1usize, 1usize), (4, 5), (5, 3), (6, 21), (7, 37), (8, 7), (9, 21), (10, 3), (11, 21), (13, 37), (37, 37)]
    {
        for width in [1usize, 7, 8, 9, 15, 16, 17, 63, 64, 65, 130, 200] {
            let m: Vec<f32> = (0..j * i_n).map(|k| rnd(k + 777)).collect();
            let (src_off, src_stride) = (3, width + 5);
            let (dst_off, dst_stride) = (2, width + 7);
            let mut want = vec![f32::NAN; dst_off + j * dst_stride];
            gemm::small_gemm_scalar(&m, j, i_n, &buf, src_off, src_stride, &mut want, dst_off, dst_stride, width);
            for isa in Isa::levels() {
                let mut dst = vec![f32::NAN; dst_off + j * dst_stride];
                gemm::small_gemm(isa, &m, j, i_n, &buf, src_off, src_stride, &mut dst, dst_off, dst_stride, width);
                // Nothing written outside the rows' covered columns (they stay NaN in both).
                assert!(same_bits(&dst, &want), "{isa:?}: j={j} i_n={i_n} width={width}");
                // The transposed-matrix entry point, given mᵀ, gives the same bits.
                let mt: Vec<f32> = (0..i_n * j).map(|k| m[(k % j) * i_n + k / j]).collect();
                let mut dst_t = vec![f32::NAN; dst_off + j * dst_stride];
                gemm::small_gemm_tn(
                    isa, &mt, j, i_n, &buf, src_off, src_stride, &mut dst_t, dst_off, dst_stride, width,
                );
                assert!(same_bits(&dst_t, &want), "{isa:?} (transposed): j={j} i_n={i_n} width={width}");
            }
            // The reference against f64 sums.
            for r in 0..j {
                for c in 0..width {
                    let (mut s, mut mag) = (0f64, 0f64);
                    for i in 0..i_n {
                        let p = f64::from(m[r * i_n + i]) * f64::from(buf[src_off + i * src_stride + c]);
                        s += p;
                        mag += p.abs();
                    }
                    let got = f64::from(want[dst_off + r * dst_stride + c]);
                    assert!((got - s).abs() <= 1e-5 * mag + 1e-30, "j={j} i={i_n} w={width} ({r},{c})");
                }
            }
        }
    }
}

#[test]
fn mode_products_match_the_reference_at_every_level() {
    // The mode product of a strided 3-mode block in each mode, at every level: the tiles give the scalar
    // reference's bits, and faer's GEMM (the Scalar level) agrees within f32 rounding.
    let dims = [3usize, 7, 5];
    let (cols, rs) = (19, 23);
    let rows: usize = dims.iter().product();
    let data: Vec<f32> = (0..rows * rs).map(|k| rnd(k + 5)).collect();
    let b = BlockRef { data: &data, dims: &dims, cols, row_stride: rs };
    let strides = crate::tensor::factor_strides(&dims);
    for n in 0..3 {
        let j = dims[n] + 2;
        let mv: Vec<f32> = (0..j * dims[n]).map(|k| rnd(k + 31)).collect();
        let m = faer::MatRef::from_row_major_slice(&mv, j, dims[n]);
        // want[(fo, c)] with the output multi-index fo over dims with mode n of size j.
        let mut odims = dims;
        odims[n] = j;
        let ostrides = crate::tensor::factor_strides(&odims);
        let orows: usize = odims.iter().product();
        let mut want = vec![0f32; orows * cols];
        for fo in 0..orows {
            let r = (fo / ostrides[n]) % j;
            let base_in = (0..3).filter(|&q| q != n).map(|q| (fo / ostrides[q]) % odims[q] * strides[q]).sum::<usize>();
            for c in 0..cols {
                let mut s = 0f32;
                for i in 0..dims[n] {
                    s = mv[r * dims[n] + i].mul_add(data[(base_in + i * strides[n]) * rs + c], s);
                }
                want[fo * cols + c] = s;
            }
        }
        for isa in Isa::levels() {
            let mut out = block::Block::new();
            block::mode_dot_into_at(isa, &b, n, m, &mut out);
            assert_eq!(out.dims, odims);
            if isa > Isa::Scalar {
                assert!(same_bits(out.values(), &want), "{isa:?}: mode {n}");
            } else {
                for (k, (&g, &w)) in out.values().iter().zip(&want).enumerate() {
                    assert!((g - w).abs() <= 1e-5 * (1.0 + w.abs()), "Scalar: mode {n} at {k}: {g} against {w}");
                }
            }
        }
    }
}

#[test]
fn last_product_gives_the_scalar_reference_bits_at_every_level() {
    // (outer, I_n, J, texels, row stride): every count of columns past a full vector of 16 (J mod 16) and of 8,
    // with and without texel lanes, partial tiles of texels (texels mod 16 and mod 12, 6, 4), partial groups of
    // outer indices, a single column, and strided blocks.
    let mut cases = vec![(11usize, 37usize, 37usize, 45usize, 45usize), (1, 1, 1, 1, 1), (2, 61, 53, 16, 16)];
    for j in 1..=49 {
        cases.push((1 + j % 9, 5 + (j * 7) % 40, j, 16 + j % 17, 16 + j % 17 + j % 3));
    }
    for &(outer, i_n, j, c, rs) in &cases {
        let data: Vec<f32> = (0..outer * i_n * rs).map(|k| rnd(k + 7 * c)).collect();
        let dims = [outer, i_n];
        let y = BlockRef { data: &data, dims: &dims, cols: c, row_stride: rs };
        let jp = j.div_ceil(16) * 16;
        let mut m = vec![0f32; i_n * jp];
        for i in 0..i_n {
            for r in 0..j {
                m[i * jp + r] = rnd(1000 + i * j + r);
            }
        }
        let p = outer * j;
        let mut want = vec![f32::NAN; c * p];
        last_product::last_product_scalar(&y, outer, i_n, &m, j, &mut want);
        for isa in Isa::levels() {
            let mut out = vec![f32::NAN; c * p];
            last_product::last_product(isa, &y, outer, i_n, &m, j, &mut out, &mut Vec::new());
            assert!(same_bits(&out, &want), "{isa:?}: {outer}×{i_n}→{j}, {c} texels, stride {rs}");
        }
    }
}

#[test]
fn weighted_rows_match_the_reference_at_every_level() {
    // Every tail: 16-wide blocks, 4-wide blocks and scalar lanes, with and without a start value in `out`.
    for (m, n) in [(48usize, 49usize), (16, 3), (21, 7), (3, 5), (0, 4), (37, 0)] {
        let rows: Vec<f64> = (0..m * n).map(|k| ((k * 37 % 101) as f64 - 50.0) / 7.0).collect();
        let b: Vec<f64> = (0..n).map(|k| ((k * 13 % 29) as f64 - 14.0) / 3.0).collect();
        let start: Vec<f64> = (0..m).map(|r| r as f64 * 0.25).collect();
        // The f32 rows hold multiples of 1/7 rounded to f32; the f64 sums of their products (small rationals times
        // f32 values, so sums in any order agree to rounding).
        let rows32: Vec<f32> = rows.iter().map(|&x| x as f32).collect();
        let want32: Vec<f64> =
            (0..m).map(|r| start[r] + (0..n).map(|k| b[k] * f64::from(rows32[k * m + r])).sum::<f64>()).collect();
        for isa in Isa::levels() {
            let mut out32 = start.clone();
            rows::weighted_rows_f32(isa, &rows32, &b, &mut out32);
            for (r, (&o, &w)) in out32.iter().zip(&want32).enumerate() {
                assert!(
                    (o - w).abs() <= 1e-12 * (1.0 + w.abs()),
                    "{isa:?} (f32 rows), m = {m}, n = {n}, out[{r}] = {o}"
                );
            }
        }
    }
}

#[test]
fn distances_match_the_reference_at_every_level() {
    // Every tail of the 4-wide blocks; the points include the query itself (distance 0, clamped at 0).
    for m in [1usize, 3, 4, 5, 48, 49] {
        let dim = 9;
        let point = |n: usize| -> Vec<f64> { (0..dim).map(|d| rnd(n * dim + d) as f64).collect() };
        let x = point(0);
        let coords: Vec<f64> = (0..dim).flat_map(|d| (0..m).map(move |n| rnd(n * dim + d) as f64)).collect();
        let norms: Vec<f64> = (0..m).map(|n| point(n).iter().map(|v| v * v).sum()).collect();
        let want: Vec<f64> =
            (0..m).map(|n| point(n).iter().zip(&x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt()).collect();
        for isa in Isa::levels() {
            let mut out = vec![f64::NAN; m];
            rows::distances_f64(isa, &coords, &norms, &x, &mut out);
            for (n, (&o, &w)) in out.iter().zip(&want).enumerate() {
                // |x|² + |e|² − 2x·e cancels to about 1e-15 of |x|², so a distance near 0 errs by about 3e-8.
                assert!((o - w).abs() <= 1e-7, "{isa:?}, m = {m}, point {n}: {o} vs {w}");
            }
        }
    }
}

#[test]
fn dot_products_match_the_reference_at_every_level() {
    for n in [0usize, 1, 7, 8, 9, 15, 16, 17, 31, 32, 33, 63, 64, 65, 100, 1647] {
        let a: Vec<f32> = (0..n).map(|i| rnd(i + 3)).collect();
        let h: Vec<f16> = a.iter().map(|&x| f16::from_f32(x)).collect();
        let b: Vec<f32> = (0..n).map(|i| rnd(i + 90_000)).collect();
        let r: f64 = a.iter().zip(&b).map(|(&x, &y)| f64::from(x) * f64::from(y)).sum();
        let rh: f64 = h.iter().zip(&b).map(|(&x, &y)| f64::from(x.to_f32()) * f64::from(y)).sum();
        let norm: f64 = a.iter().zip(&b).map(|(&x, &y)| (f64::from(x) * f64::from(y)).abs()).sum::<f64>().max(1.0);
        let plain = dot::dot_plain(&a, &b);
        assert!((f64::from(plain) - r).abs() <= 1e-6 * norm, "plain n={n}");
        for isa in Isa::levels() {
            let d = dot::dot_f32(isa, &a, &b);
            assert!((f64::from(d) - r).abs() <= 1e-6 * norm, "{isa:?} f32 n={n}: {d} against {r}");
            if isa == Isa::Scalar {
                assert_eq!(d.to_bits(), plain.to_bits(), "Scalar is the portable loop");
            }
            let mut scratch = vec![0f32; n];
            let d16 = dot::dot_f16(isa, &h, &b, &mut scratch);
            assert!((f64::from(d16) - rh).abs() <= 1e-6 * norm, "{isa:?} f16 n={n}: {d16} against {rh}");
            let p16 = dot::dot_f16_plain(isa, &h, &b, &mut scratch);
            assert!((f64::from(p16) - rh).abs() <= 1e-6 * norm, "{isa:?} f16 plain n={n}");
        }
    }
}

#[test]
fn transposes_match_the_definition_at_every_level() {
    for (rows, cols) in [(1, 1), (1, 9), (9, 1), (7, 7), (8, 8), (9, 17), (13, 29), (64, 72), (407, 37), (3, 100)] {
        let src: Vec<f32> = (0..rows * cols).map(|k| k as f32 * 0.5 - 7.0).collect();
        let mut want = vec![0f32; rows * cols];
        for i in 0..rows {
            for j in 0..cols {
                want[j * rows + i] = src[i * cols + j];
            }
        }
        let mut b = vec![f32::NAN; rows * cols];
        transpose::transpose_into(&src, rows, cols, &mut b, |x| x);
        assert!(same_bits(&b, &want), "portable {rows}×{cols}");
        for isa in Isa::levels() {
            let mut a = vec![f32::NAN; rows * cols];
            transpose::transpose_f32_at(isa, &src, rows, cols, &mut a);
            assert!(same_bits(&a, &want), "{isa:?} {rows}×{cols}");
        }
    }
}
