//! The public API of tt-core as a library user meets it: ndarray views of the data tensor, the basis and the mode
//! matrices over the crate's own memory (pointer equality), the round trips, and ranks keyed by mode name.

use nalgebra::DMatrix;
use tt_core::basis::reconstruct;
use tt_core::fit::{compress, fit, FitOptions};
use tt_core::hooi::HooiOptions;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::model::{matrix_from_array, matrix_view};
use tt_core::ndarray::{Array2, Array3, ArrayD, IxDyn, ShapeBuilder};
use tt_core::{Basis, DataTensor, Direction, FactorMode, ImageFormat, Ranks, TensorTexture, TtError, ValueEncoding};

/// A value of (t, i, v) that no index mix-up can reproduce.
fn value(t: usize, i: usize, v: usize) -> f32 {
    (t * 10_000 + i * 100 + v) as f32
}

/// Pseudo-random values in [-1, 1) (SplitMix64).
fn noise(seed: u64, n: usize) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

#[test]
fn data_tensor_view_is_the_tensor_memory_in_paper_axis_order() {
    let (t, ni, nv) = (7, 3, 5);
    let d = DataTensor::from_fn(t, &[ni, nv], |x, idx| value(x, idx[0], idx[1])).unwrap();
    let a = d.view();
    assert_eq!(a.shape(), &[t, ni, nv]);
    assert_eq!(a.as_ptr(), d.as_slice().as_ptr(), "the view must not copy");
    for x in 0..t {
        for i in 0..ni {
            for v in 0..nv {
                assert_eq!(a[[x, i, v]], value(x, i, v), "entry ({x}, {i}, {v})");
            }
        }
    }
    let a3 = d.view().into_dimensionality::<tt_core::ndarray::Ix3>().unwrap();
    assert_eq!(a3[[6, 2, 4]], value(6, 2, 4));

    // Writing through the mutable view lands in the tensor's own storage.
    let mut d = d;
    d.view_mut()[[2, 1, 3]] = -1.0;
    assert_eq!(d.get(2, &[1, 3]), -1.0);
    assert_eq!(d.as_slice()[(nv + 3) * t + 2], -1.0, "illum 1, view 3, texel 2");
}

#[test]
fn from_array_takes_an_image_stack_without_a_copy_and_copies_other_layouts() {
    let (t, ni, nv) = (6, 4, 3);
    // A user's image stack, standard layout [illum, view, texel].
    let stack = Array3::from_shape_fn((ni, nv, t), |(i, v, x)| value(x, i, v));
    let buffer = stack.as_ptr();
    let d = DataTensor::from_array(stack.permuted_axes([2, 0, 1])).unwrap();
    assert_eq!(d.as_slice().as_ptr(), buffer, "the stack's buffer must become the tensor's");
    assert_eq!((d.texels(), d.factor_dims()), (t, &[ni, nv][..]));
    assert_eq!(d.get(5, &[3, 2]), value(5, 3, 2));

    // A standard-layout [texel, illum, view] array is not the tensor's layout: copied, with the same values.
    let c = Array3::from_shape_fn((t, ni, nv), |(x, i, v)| value(x, i, v));
    let e = DataTensor::from_array(c).unwrap();
    assert_eq!(e, d);
    // So is a column-major one, and a sliced one (a view over part of a larger buffer).
    let f = Array3::from_shape_fn((t, ni, nv).f(), |(x, i, v)| value(x, i, v));
    assert_eq!(DataTensor::from_array(f).unwrap(), d);
    let big = Array3::from_shape_fn((ni + 1, nv, t), |(i, v, x)| if i == 0 { f32::NAN } else { value(x, i - 1, v) });
    let part = big.slice_move(tt_core::ndarray::s![1.., .., ..]);
    assert_eq!(DataTensor::from_array(part.permuted_axes([2, 0, 1])).unwrap(), d);

    assert!(matches!(DataTensor::from_array(ArrayD::<f32>::zeros(IxDyn(&[4]))), Err(TtError::EmptyMode { .. })));
    assert!(matches!(DataTensor::from_array(Array3::<f32>::zeros((4, 0, 2))), Err(TtError::EmptyMode { .. })));
}

#[test]
fn data_tensor_round_trips_through_an_owned_array_without_a_copy() {
    let d = DataTensor::from_vec(noise(1, 5 * 3 * 4 * 2), 5, &[3, 4, 2]).unwrap();
    let want = d.clone();
    let buffer = d.as_slice().as_ptr();
    let a = d.into_array();
    assert_eq!(a.as_ptr(), buffer);
    assert_eq!(a.shape(), &[5, 3, 4, 2]);
    assert_eq!(a[[4, 2, 3, 1]], want.get(4, &[2, 3, 1]));
    let back = DataTensor::from_array(a).unwrap();
    assert_eq!(back.as_slice().as_ptr(), buffer);
    assert_eq!(back, want);
}

#[test]
fn basis_view_is_its_storage_and_from_array_takes_ownership() {
    let (t, r) = (9, [2, 3]);
    let values = noise(2, t * 6);
    let b = Basis::from_f32(t, r.to_vec(), values.clone()).unwrap();
    let v = b.view().unwrap();
    assert_eq!(v.shape(), &[t, 2, 3]);
    let tt_core::BasisValues::F32(storage) = b.values() else { panic!("f32 basis") };
    assert_eq!(v.as_ptr(), storage.as_ref().as_ref().as_ptr(), "the view must not copy");
    // Texel-major: T[t, r1, r2] at t·6 + r1·3 + r2.
    assert_eq!(v[[7, 1, 2]], values[7 * 6 + 5]);
    assert!(b.view_f16().is_none());
    let h = b.to_f16();
    assert!(h.view().is_none());
    assert_eq!(h.view_f16().unwrap()[[7, 1, 2]].to_f32(), half::f16::from_f32(values[7 * 6 + 5]).to_f32());

    let a = Array3::from_shape_vec((t, 2, 3), values.clone()).unwrap();
    let buffer = a.as_ptr();
    let c = Basis::from_array(a).unwrap();
    assert_eq!((c.texels(), c.ranks()), (t, &r[..]));
    assert_eq!(c.view().unwrap().as_ptr(), buffer, "a standard-layout array's buffer must become the basis's");
    // Another layout is copied into the texel-major one.
    let f = Array3::from_shape_fn((t, 2, 3).f(), |(x, i, j)| values[x * 6 + i * 3 + j]);
    assert_eq!(Basis::from_array(f).unwrap().to_f32_vec(), values);
}

#[test]
fn mode_matrix_views_share_the_column_major_storage() {
    let u = DMatrix::<f64>::from_fn(5, 3, |i, j| (i * 10 + j) as f64);
    let v = matrix_view(&u);
    assert_eq!(v.dim(), (5, 3), "rows = samples");
    assert_eq!(v.as_ptr(), u.as_ptr());
    assert_eq!(v.strides(), &[1, 5]);
    for i in 0..5 {
        for j in 0..3 {
            assert_eq!(v[[i, j]], u[(i, j)]);
        }
    }
    let dirs: Vec<Direction> = (0..5).map(|k| Direction::from_degrees(10.0 * k as f64, 0.0).unwrap()).collect();
    let m = FactorMode { name: VIEW.into(), directions: dirs.clone(), u: u.clone(), sigma: vec![], merges: vec![] };
    assert_eq!(m.u_view().as_ptr(), m.u.as_ptr());

    // A column-major ndarray hands over its buffer; a row-major one is copied with the same entries.
    let f = Array2::from_shape_fn((5, 3).f(), |(i, j)| (i * 10 + j) as f64);
    let buffer = f.as_ptr();
    let g = FactorMode::from_array(VIEW, dirs, f, vec![]).unwrap();
    assert_eq!(g.u.as_ptr(), buffer);
    assert_eq!(g.u, u);
    assert_eq!(matrix_from_array(Array2::from_shape_fn((5, 3), |(i, j)| (i * 10 + j) as f64)).unwrap(), u);
}

fn dirs(n: usize, phi: f64) -> Vec<Direction> {
    (0..n).map(|k| Direction::from_degrees(5.0 + 8.0 * k as f64, phi).unwrap()).collect()
}

fn format(texels: usize) -> ImageFormat {
    ImageFormat { width: texels, height: 1, channels: 1, encoding: ValueEncoding::Float, linearized: false }
}

/// The largest principal angle between the column spaces of two orthonormal matrices.
fn largest_principal_angle(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let s = (a.transpose() * b).svd(false, false).singular_values;
    s.iter().fold(f64::INFINITY, |m, &x| m.min(x)).clamp(-1.0, 1.0).acos()
}

/// `max |a − b| / max |b|`.
fn rel_max(a: &[f32], b: &[f32]) -> f32 {
    let scale = b.iter().fold(0f32, |m, x| m.max(x.abs()));
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

#[test]
fn ranks_by_name_give_the_same_model_whatever_the_mode_order() {
    let (t, ni, nv) = (40, 6, 7);
    // A sum of separable terms of decaying weight plus a little noise: a well-separated optimum at any ranks.
    let (p, q, r, e) = (noise(3, 5 * t), noise(4, 5 * ni), noise(5, 5 * nv), noise(6, t * ni * nv));
    let at = |x: usize, i: usize, v: usize| {
        let terms: f32 = (0..5).map(|k| p[k * t + x] * q[k * ni + i] * r[k * nv + v] / (1 + k * k) as f32).sum();
        terms + 0.01 * e[(i * nv + v) * t + x]
    };
    let iv = DataTensor::from_fn(t, &[ni, nv], |x, k| at(x, k[0], k[1])).unwrap();
    let vi = DataTensor::from_fn(t, &[nv, ni], |x, k| at(x, k[1], k[0])).unwrap();
    let (ri, rv) = (2, 4);
    let opts = |ranks: Ranks| FitOptions { ranks, max_iter: 200, tol: 0.0 };
    let a = fit(&iv, &[ILLUM, VIEW], &opts(Ranks::new().with(ILLUM, ri).with(VIEW, rv))).unwrap();
    let b = fit(&vi, &[VIEW, ILLUM], &opts(Ranks::new().with(ILLUM, ri).with(VIEW, rv))).unwrap();
    assert_eq!(a.basis.ranks(), &[ri, rv]);
    assert_eq!(b.basis.ranks(), &[rv, ri]);
    assert!((a.stats.error_sq - b.stats.error_sq).abs() <= 1e-4 * a.stats.error_sq, "{:?} {:?}", a.stats, b.stats);
    assert!(largest_principal_angle(&a.u[0], &b.u[1]) < 1e-3, "illumination subspaces differ");
    assert!(largest_principal_angle(&a.u[1], &b.u[0]) < 1e-3, "view subspaces differ");
    // The same approximation of every sample image (eq. 8 with each fit's own coefficient rows).
    for (i, v) in [(0, 0), (5, 6), (2, 3)] {
        let x = reconstruct(&a.basis, &a.u, &[i, v]).unwrap();
        let y = reconstruct(&b.basis, &b.u, &[v, i]).unwrap();
        assert!(rel_max(&x, &y) < 1e-3, "image ({i}, {v})");
    }

    // The directions are attached by name, whatever order they are given in.
    let (ld, vd) = (dirs(ni, 0.0), dirs(nv, 90.0));
    let ma = a.into_model(format(t), vec![(VIEW.into(), vd.clone()), (ILLUM.into(), ld.clone())]).unwrap();
    let mb = b.into_model(format(t), vec![(ILLUM.into(), ld.clone()), (VIEW.into(), vd.clone())]).unwrap();
    for m in [&ma, &mb] {
        assert_eq!(m.mode(ILLUM).unwrap().directions, ld);
        assert_eq!(m.mode(VIEW).unwrap().directions, vd);
        assert_eq!(m.ranks().get(ILLUM), Some(ri));
        assert_eq!(m.ranks().get(VIEW), Some(rv));
    }
    assert_eq!(mb.modes[0].name, VIEW, "the model keeps the data's mode order");

    // Compressing either model by name gives the same ranks per mode and the same error.
    let hooi = HooiOptions { max_iter: 200, tol: 0.0 };
    let to = Ranks::from([(VIEW, 3), (ILLUM, 1)]);
    let (ca, cb) = (compress(&ma, &to, &hooi, &|_| {}).unwrap(), compress(&mb, &to, &hooi, &|_| {}).unwrap());
    for c in [&ca, &cb] {
        assert_eq!((c.mode(ILLUM).unwrap().rank(), c.mode(VIEW).unwrap().rank()), (1, 3));
    }
    assert!((ca.stats.error_sq - cb.stats.error_sq).abs() <= 1e-4 * ca.stats.error_sq);
    // A mode left out keeps its current rank.
    let c = compress(&mb, &Ranks::from([(VIEW, 2)]), &hooi, &|_| {}).unwrap();
    assert_eq!(c.ranks(), Ranks::from([(VIEW, 2), (ILLUM, ri)]));
}

#[test]
fn unknown_and_repeated_mode_names_are_typed_errors() {
    let d = DataTensor::from_vec(noise(4, 10 * 3 * 4), 10, &[3, 4]).unwrap();
    let with = |ranks: Ranks| fit(&d, &[ILLUM, VIEW], &FitOptions { ranks, ..Default::default() });
    match with(Ranks::from([(ILLUM, 2), ("light", 2)])) {
        Err(TtError::UnknownMode { name, known }) => {
            assert_eq!(name, "light");
            assert_eq!(known, [ILLUM, VIEW]);
        }
        other => panic!("expected UnknownMode, got {other:?}"),
    }
    let msg = with(Ranks::from([("light", 2)])).unwrap_err().to_string();
    assert!(msg.contains("`light`") && msg.contains("illum, view"), "{msg}");
    assert_eq!(with(Ranks::from([(VIEW, 2), (VIEW, 3)])).unwrap_err(), TtError::DuplicateMode { name: VIEW.into() });
    assert!(
        matches!(with(Ranks::from([(VIEW, 5)])), Err(TtError::Rank { mode: 1, rank: 5, max: 4, ref name }) if name == VIEW)
    );
    let same = fit(&d, &[VIEW, VIEW], &FitOptions::default());
    assert_eq!(same.unwrap_err(), TtError::DuplicateMode { name: VIEW.into() });

    let f = || fit(&d, &[ILLUM, VIEW], &FitOptions::default()).unwrap();
    let (l, v) = (dirs(3, 0.0), dirs(4, 90.0));
    let unknown = f().into_model(format(10), vec![(ILLUM.into(), l.clone()), ("light".into(), v.clone())]);
    assert!(matches!(unknown, Err(TtError::UnknownMode { .. })));
    let twice = f().into_model(format(10), vec![(ILLUM.into(), l.clone()), (ILLUM.into(), l.clone())]);
    assert_eq!(twice.unwrap_err(), TtError::DuplicateMode { name: ILLUM.into() });

    let m: TensorTexture = f().into_model(format(10), vec![(ILLUM.into(), l), (VIEW.into(), v)]).unwrap();
    let hooi = HooiOptions::default();
    assert!(matches!(compress(&m, &Ranks::from([("time", 1)]), &hooi, &|_| {}), Err(TtError::UnknownMode { .. })));
    let mut dup = m.clone();
    dup.modes[1].name = ILLUM.into();
    assert_eq!(dup.validate().unwrap_err(), TtError::DuplicateMode { name: ILLUM.into() });
}
