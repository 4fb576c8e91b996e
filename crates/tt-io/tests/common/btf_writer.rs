//! An independent writer of Bonn `.btf` files for the tests and the `make_btf` example, written byte by byte from
//! btflib's writer (`matlab/@btf/private/write_ubo_dfmf.m`, `write_common_header.m`, `write_meta_data.m`,
//! `write_bidir_sampling.m`), never through the reader under test. Fields can be made to lie, for the error tests.
#![allow(dead_code)]

/// One channel's factorisation: `u` is `rows × C` and `sxv` is `cols × C`, both row-major in file order (U row
/// `v·nL + l` for DFMF; `(v·nL + l)·channels + c` for FMF), values already representable in the scalar size.
#[derive(Clone, Debug)]
pub struct Factor {
    pub s: Vec<f64>,
    pub u: Vec<f64>,
    pub sxv: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct Spec {
    pub signature: String,
    pub version: u32,
    pub cosine: u32,
    pub xml: String,
    pub channel_names: Vec<String>,
    /// (θ, φ) radians.
    pub views: Vec<(f32, f32)>,
    pub lights: Vec<(f32, f32)>,
    /// Per view light list, overriding `lights` (to make them differ).
    pub lights_per_view: Option<Vec<Vec<(f32, f32)>>>,
    pub width: u32,
    pub height: u32,
    pub rotations: u32,
    pub colour_model: i32,
    pub scalar: u8,
    /// DFMF: one per channel; FMF: exactly one.
    pub factors: Vec<Factor>,
    /// Added to the true header size when written.
    pub header_size_adjust: i64,
    pub max_components: Option<u32>,
    pub rows: Option<u32>,
    pub cols: Option<u32>,
    /// FMF12FCER extended header version and dynamic range reduction.
    pub fmf_header_version: u8,
    pub drr: u32,
}

impl Spec {
    pub fn dfmf(
        views: Vec<(f32, f32)>,
        lights: Vec<(f32, f32)>,
        width: u32,
        height: u32,
        factors: Vec<Factor>,
    ) -> Self {
        Spec {
            signature: "!DFMF08FCR".into(),
            version: 4,
            cosine: 0,
            xml: "<measurement/>".into(),
            channel_names: (0..factors.len()).map(|c| ["R", "G", "B", "X", "Y"][c % 5].to_string()).collect(),
            views,
            lights,
            lights_per_view: None,
            width,
            height,
            rotations: 0,
            colour_model: 0,
            scalar: 2,
            factors,
            header_size_adjust: 0,
            max_components: None,
            rows: None,
            cols: None,
            fmf_header_version: 1,
            drr: 0,
        }
    }
}

fn put_u32(b: &mut Vec<u8>, x: u32) {
    b.extend_from_slice(&x.to_le_bytes());
}

fn put_f32(b: &mut Vec<u8>, x: f32) {
    b.extend_from_slice(&x.to_le_bytes());
}

/// `x` rounded to what a scalar of `s` bytes stores.
pub fn quant(x: f64, s: u8) -> f64 {
    match s {
        2 => half::f16::from_f64(x).to_f64(),
        4 => x as f32 as f64,
        _ => x,
    }
}

fn put_scalar(b: &mut Vec<u8>, x: f64, s: u8) {
    match s {
        2 => b.extend_from_slice(&half::f16::from_f64(x).to_bits().to_le_bytes()),
        4 => b.extend_from_slice(&(x as f32).to_le_bytes()),
        8 => b.extend_from_slice(&x.to_le_bytes()),
        // An unsupported size still writes 4 bytes, so only the size field is wrong.
        _ => b.extend_from_slice(&(x as f32).to_le_bytes()),
    }
}

/// `write_common_header.m:27-44`, with `write_meta_data.m:28-102` and `write_bidir_sampling.m:28-45`.
fn common_header(b: &mut Vec<u8>, sp: &Spec) {
    b.extend_from_slice(sp.signature.as_bytes());
    let v = sp.version;
    let mut size = 4 + 4 + 3 * 80 + 4 + 12;
    if v > 1 {
        size += 4;
    }
    if v > 2 {
        size += 4 + sp.xml.len();
    }
    if v > 3 {
        size += 4 + sp.channel_names.iter().map(|c| 4 + c.len()).sum::<usize>();
    }
    put_u32(b, (size as i64 + sp.header_size_adjust) as u32);
    put_u32(b, v);
    for text in ["Bonn test dome", "test sensor", "test LEDs"] {
        let mut f = [0u8; 80];
        f[..text.len()].copy_from_slice(text.as_bytes());
        b.extend_from_slice(&f);
    }
    put_f32(b, 7.5);
    for s in [1.0f32, 0.9, 1.1] {
        put_f32(b, s);
    }
    if v > 1 {
        put_u32(b, sp.cosine);
    }
    if v > 2 {
        put_u32(b, sp.xml.len() as u32);
        b.extend_from_slice(sp.xml.as_bytes());
    }
    if v > 3 {
        put_u32(b, sp.channel_names.len() as u32);
        for c in &sp.channel_names {
            put_u32(b, c.len() as u32);
            b.extend_from_slice(c.as_bytes());
        }
    }
    put_u32(b, sp.views.len() as u32);
    for (k, &(t, p)) in sp.views.iter().enumerate() {
        put_f32(b, t);
        put_f32(b, p);
        let lights = sp.lights_per_view.as_ref().map_or(&sp.lights, |l| &l[k]);
        put_u32(b, lights.len() as u32);
        for &(t, p) in lights {
            put_f32(b, t);
            put_f32(b, p);
        }
    }
    put_u32(b, sp.width);
    put_u32(b, sp.height);
    if sp.signature.ends_with('R') {
        put_u32(b, sp.rotations);
        for r in 0..sp.rotations * 9 {
            put_f32(b, if r % 4 == 0 { 1.0 } else { 0.0 });
        }
    }
}

/// `write_ubo_dfmf.m:33-63` (with the scalar size a parameter instead of always half).
pub fn write_dfmf(sp: &Spec) -> Vec<u8> {
    let mut b = Vec::new();
    common_header(&mut b, sp);
    let c_max = sp.factors.iter().map(|f| f.s.len()).max().unwrap_or(0) as u32;
    put_u32(&mut b, sp.max_components.unwrap_or(c_max));
    b.extend_from_slice(&sp.colour_model.to_le_bytes());
    for _ in 0..3 {
        put_f32(&mut b, 0.0);
    }
    for k in 0..9 {
        put_f32(&mut b, if k % 4 == 0 { 1.0 } else { 0.0 });
    }
    let nlv = (sp.views.len() * sp.lights.len()) as u32;
    for f in &sp.factors {
        let c = f.s.len();
        b.push(sp.scalar);
        put_u32(&mut b, c as u32);
        put_u32(&mut b, sp.rows.unwrap_or(nlv));
        put_u32(&mut b, sp.cols.unwrap_or(sp.width * sp.height));
        for &x in f.s.iter().chain(&f.u).chain(&f.sxv) {
            put_scalar(&mut b, x, sp.scalar);
        }
        assert_eq!(f.u.len(), nlv as usize * c);
        assert_eq!(f.sxv.len(), (sp.width * sp.height) as usize * c);
    }
    b
}

/// The FMF layout of btflib's reader (`read_ubo_fmf.m:29-78`; btflib ships no FMF writer): one factorisation
/// whose U rows interleave the channels.
pub fn write_fmf(sp: &Spec) -> Vec<u8> {
    let mut b = Vec::new();
    common_header(&mut b, sp);
    if sp.signature == "!FMF12FCER" {
        b.push(sp.fmf_header_version);
        if sp.fmf_header_version >= 1 {
            put_u32(&mut b, sp.drr);
        }
    }
    let f = &sp.factors[0];
    let c = f.s.len() as u32;
    put_u32(&mut b, sp.max_components.unwrap_or(c));
    b.push(sp.scalar);
    put_u32(&mut b, c);
    let rows = (sp.channel_names.len() * sp.views.len() * sp.lights.len()) as u32;
    put_u32(&mut b, sp.rows.unwrap_or(rows));
    put_u32(&mut b, sp.cols.unwrap_or(sp.width * sp.height));
    for &x in f.s.iter().chain(&f.u).chain(&f.sxv) {
        put_scalar(&mut b, x, sp.scalar);
    }
    b
}

/// A random half-float RGB DFMF file of `[nv, nl, w, h, c]`: `nv` views × `nl` lights × `w × h` texels with `c`
/// components per channel
/// (U entries in [−0.5, 0.5), SxV entries scaled by `sxv_scale`, S falling as 10/(k+1)), for benchmarks and tests
/// that need data of a given shape, not of a given look. Directions: θ = `theta_step`·k, φ rising by 0.3 rad.
pub fn random_dfmf(shape: [usize; 5], seed: u64, sxv_scale: f64, theta_step: f32) -> Vec<u8> {
    write_dfmf(&random_dfmf_spec(shape, seed, sxv_scale, theta_step))
}

/// The [`Spec`] that [`random_dfmf`] writes, for tests that change a field first.
pub fn random_dfmf_spec([nv, nl, w, h, c]: [usize; 5], seed: u64, sxv_scale: f64, theta_step: f32) -> Spec {
    let mut st = seed;
    let mut rnd = || {
        st = st.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((st >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let factors = (0..3)
        .map(|_| Factor {
            s: (0..c).map(|k| quant(10.0 / (k + 1) as f64, 2)).collect(),
            u: (0..nv * nl * c).map(|_| quant(rnd(), 2)).collect(),
            sxv: (0..w * h * c).map(|_| quant(rnd() * sxv_scale, 2)).collect(),
        })
        .collect();
    let dirs = |n: usize, a: f32| (0..n).map(|k| (theta_step * k as f32, a + 0.3 * k as f32)).collect();
    Spec::dfmf(dirs(nv, 0.3), dirs(nl, -1.0), w as u32, h as u32, factors)
}
