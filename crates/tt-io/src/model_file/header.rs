//! The safetensors header a [`super::ModelWriter`] writes: the JSON of the metadata and the tensor entries, padded
//! to a length reserved from the tensors alone, so that it can be rewritten in place once the checksum is known.

use std::collections::BTreeMap;

use safetensors::Dtype;

use super::checksum::dtype_name;
use super::spec::{KEY_CHECKSUM, META_ROOM};

/// One tensor's entry in the header.
pub(super) struct Entry {
    pub(super) name: String,
    pub(super) dtype: Dtype,
    pub(super) shape: Vec<usize>,
    pub(super) byte_len: usize,
}

/// The reserved header length and the header JSON with a placeholder checksum; an error when the metadata takes
/// more than the [`META_ROOM`] the header holds.
pub(super) fn provisional_header(entries: &[Entry], kv: &BTreeMap<String, String>) -> Result<(usize, String), String> {
    let header_len = reserved_header_len(entries);
    let mut provisional = kv.clone();
    provisional.insert(KEY_CHECKSUM.into(), "0".repeat(16));
    let h = header_json(entries, &provisional);
    if h.len() > header_len {
        return Err(format!(
            "the metadata takes {} bytes, over the {META_ROOM} the header holds",
            h.len() - header_json(entries, &BTreeMap::new()).len()
        ));
    }
    Ok((header_len, h))
}

/// The header length for `entries`: their JSON entries plus [`META_ROOM`], rounded up to 8 (the alignment the
/// data needs).
pub(super) fn reserved_header_len(entries: &[Entry]) -> usize {
    (header_json(entries, &BTreeMap::new()).len() + META_ROOM).div_ceil(8) * 8
}

/// `h` padded with spaces to `len` bytes.
pub(super) fn pad(mut h: String, len: usize) -> String {
    while h.len() < len {
        h.push(' ');
    }
    h
}

/// Appends `s` as a JSON string literal, escaped as serde_json (and so safetensors) escapes it.
fn json_str(out: &mut String, s: &str) {
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\u{08}' => out.push_str("\\b"),
            '\u{0c}' => out.push_str("\\f"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
}

/// The safetensors header JSON for `entries` (in data order) and `meta`: `__metadata__` first (keys sorted), then
/// the tensors in data order with contiguous offsets, as `safetensors::serialize` lays it out (a unit test compares
/// the two), unpadded.
pub(super) fn header_json(entries: &[Entry], meta: &BTreeMap<String, String>) -> String {
    let mut h = String::from("{\"__metadata__\":{");
    for (i, (k, v)) in meta.iter().enumerate() {
        if i > 0 {
            h.push(',');
        }
        json_str(&mut h, k);
        h.push(':');
        json_str(&mut h, v);
    }
    h.push('}');
    let mut offset = 0usize;
    for e in entries {
        h.push(',');
        json_str(&mut h, &e.name);
        h.push_str(&format!(":{{\"dtype\":\"{}\",\"shape\":[", dtype_name(e.dtype)));
        let dims: Vec<String> = e.shape.iter().map(|d| d.to_string()).collect();
        h.push_str(&dims.join(","));
        let end = offset + e.byte_len;
        h.push_str(&format!("],\"data_offsets\":[{offset},{end}]}}"));
        offset = end;
    }
    h.push('}');
    h
}

#[cfg(test)]
mod tests {
    use std::borrow::Cow;

    use super::super::save::{f32_bytes, f64_bytes};
    use super::*;

    /// A tensor for `safetensors::serialize`, the independent writer.
    struct Raw(Dtype, Vec<usize>, Vec<u8>);

    impl safetensors::View for &Raw {
        fn dtype(&self) -> Dtype {
            self.0
        }
        fn shape(&self) -> &[usize] {
            &self.1
        }
        fn data(&self) -> Cow<'_, [u8]> {
            Cow::Borrowed(&self.2)
        }
        fn data_len(&self) -> usize {
            self.2.len()
        }
    }

    #[test]
    fn header_matches_safetensors_serialize() {
        let basis: Vec<f32> = (0..24).map(|i| i as f32 * 0.5 - 3.0).collect();
        let tensors = [
            ("u.view", Raw(Dtype::F64, vec![2, 3], f64_bytes((0..6).map(f64::from)))),
            ("basis", Raw(Dtype::F32, vec![2, 3, 4], f32_bytes(&basis).into_owned())),
            ("sigma.illum", Raw(Dtype::F64, vec![3], f64_bytes([3.0, 2.0, 1.0].into_iter()))),
        ];
        // One metadata entry, so that the reference's (hash map) order is the only order; the escapes are those
        // serde_json writes.
        let mut one = std::collections::HashMap::new();
        one.insert("quote\"back\\slash\nnl\u{1}ctl é".to_string(), "tab\there\u{7f}/".to_string());
        let reference = safetensors::serialize(tensors.iter().map(|(n, t)| (*n, t)), Some(one.clone())).unwrap();
        let mut entries: Vec<Entry> = tensors
            .iter()
            .map(|(n, t)| Entry { name: n.to_string(), dtype: t.0, shape: t.1.clone(), byte_len: t.2.len() })
            .collect();
        // Data order: the F64 tensors by name, the basis last.
        entries.sort_by(|l, r| r.dtype.cmp(&l.dtype).then(l.name.cmp(&r.name)));
        assert_eq!(entries.last().map(|x| x.name.as_str()), Some("basis"));
        let h = header_json(&entries, &one.into_iter().collect());
        let h = pad(h.clone(), h.len().div_ceil(8) * 8);
        let mut mine = (h.len() as u64).to_le_bytes().to_vec();
        mine.extend_from_slice(h.as_bytes());
        for e in &entries {
            mine.extend_from_slice(&tensors.iter().find(|(n, _)| *n == e.name).unwrap().1 .2);
        }
        assert_eq!(String::from_utf8_lossy(&mine[8..]), String::from_utf8_lossy(&reference[8..]));
        assert_eq!(mine, reference);
    }
}
