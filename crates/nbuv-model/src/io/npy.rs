//! NumPy `.npy` (format version 1.0) files of 2D arrays: shape
//! `(height, width)`, C order, little endian. The header is padded with
//! spaces and a final newline so that the data starts at a multiple of 64
//! bytes, as `numpy.save` does.

use std::path::Path;

use super::{check_dimensions, OutputError};

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// numpy's `ARRAY_ALIGN`: the data starts at a multiple of this.
const ALIGN: usize = 64;

/// An element type that `.npy` files can hold.
pub trait NpyElement: Copy + Sized {
    /// The numpy dtype string, e.g. `'<f4'`.
    const DESCR: &'static str;
    /// Size in bytes.
    const SIZE: usize;
    /// Append the little-endian bytes of `self`.
    fn put_le(self, out: &mut Vec<u8>);
    /// Decode from exactly `SIZE` little-endian bytes.
    fn get_le(bytes: &[u8]) -> Self;
}

macro_rules! npy_element {
    ($t:ty, $descr:literal) => {
        impl NpyElement for $t {
            const DESCR: &'static str = $descr;
            const SIZE: usize = std::mem::size_of::<$t>();
            #[inline]
            fn put_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            #[inline]
            fn get_le(bytes: &[u8]) -> Self {
                let mut a = [0u8; std::mem::size_of::<$t>()];
                a.copy_from_slice(bytes);
                <$t>::from_le_bytes(a)
            }
        }
    };
}

npy_element!(f32, "<f4");
npy_element!(f64, "<f8");
npy_element!(i32, "<i4");
npy_element!(u8, "|u1");
npy_element!(u16, "<u2");

/// The header dictionary numpy writes for a C-order 2D array.
fn header_dict(descr: &str, width: usize, height: usize) -> String {
    format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({height}, {width}), }}")
}

/// The bytes of a `.npy` file holding `data` as a `(height, width)` array.
/// `data.len()` must be `width * height` (not checked here).
pub fn npy_bytes<T: NpyElement>(width: usize, height: usize, data: &[T]) -> Vec<u8> {
    let dict = header_dict(T::DESCR, width, height);
    // numpy (>= 1.22) first adds spare room so that the leading dimension
    // can grow in place to GROWTH_AXIS_MAX_DIGITS = 21 digits, then pads
    // magic (6) + version (2) + header length (2) + dict + spaces + '\n' to
    // the next multiple of 64 (always at least one space).
    let spare = 21usize.saturating_sub(height.to_string().len());
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + spare + 1;
    let pad = spare + (ALIGN - unpadded % ALIGN);
    let header_len = dict.len() + pad + 1;
    let mut out = Vec::with_capacity(unpadded + pad + data.len() * T::SIZE);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header_len as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(out.len() + pad, b' ');
    out.push(b'\n');
    for &v in data {
        v.put_le(&mut out);
    }
    out
}

/// Write `data` (row-major, `width * height` elements, row 0 first) as a
/// `(height, width)` `.npy` array.
pub fn write_npy<T: NpyElement>(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    data: &[T],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    check_dimensions(path, "the data", width, height, 1, data.len())?;
    let dict_len = header_dict(T::DESCR, width, height).len();
    if dict_len + ALIGN > u16::MAX as usize {
        return Err(OutputError::invalid(
            path,
            "array header too long for .npy v1.0",
        ));
    }
    std::fs::write(path, npy_bytes(width, height, data))
        .map_err(|e| OutputError::io(path, "write the file", e))
}

/// Parse the bytes of a `.npy` file (versions 1.0 and 2.0) holding a C-order
/// 2D array of `T`; returns `(width, height, data)`. A 1D array of length
/// `n` reads as `(n, 1)`.
pub fn parse_npy<T: NpyElement>(
    path: &Path,
    bytes: &[u8],
) -> Result<(usize, usize, Vec<T>), OutputError> {
    let bad = |m: String| OutputError::invalid(path, m);
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(bad("not a .npy file (bad magic)".into()));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(bad(format!("unsupported .npy version {v}.{}", bytes[7]))),
    };
    let end = start
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| bad("truncated .npy header".into()))?;
    let header = std::str::from_utf8(&bytes[start..end])
        .map_err(|_| bad("the .npy header is not text".into()))?;
    let descr = dict_value(header, "descr").ok_or_else(|| bad("no 'descr' in header".into()))?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    if descr != T::DESCR {
        return Err(bad(format!(
            "element type {descr:?}, expected {:?}",
            T::DESCR
        )));
    }
    let fortran = dict_value(header, "fortran_order")
        .ok_or_else(|| bad("no 'fortran_order' in header".into()))?;
    if fortran != "False" {
        return Err(bad("Fortran-order arrays are not supported".into()));
    }
    let shape = dict_value(header, "shape").ok_or_else(|| bad("no 'shape' in header".into()))?;
    let dims: Vec<usize> = shape
        .trim_start_matches('(')
        .trim_end_matches(')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad(format!("bad shape {shape}")))?;
    let (width, height) = match dims[..] {
        [h, w] => (w, h),
        [n] => (n, 1),
        _ => return Err(bad(format!("shape {shape} is not 2D"))),
    };
    let count = width
        .checked_mul(height)
        .ok_or_else(|| bad(format!("shape {shape} too large")))?;
    let body = &bytes[end..];
    if body.len() != count * T::SIZE {
        return Err(bad(format!(
            "{} data bytes for shape {shape} of {descr}, expected {}",
            body.len(),
            count * T::SIZE
        )));
    }
    let data = body.chunks_exact(T::SIZE).map(T::get_le).collect();
    Ok((width, height, data))
}

/// Read a `.npy` file written by [`write_npy`] (or numpy) holding a C-order
/// 2D array of `T`; returns `(width, height, data)`.
pub fn read_npy<T: NpyElement>(
    path: impl AsRef<Path>,
) -> Result<(usize, usize, Vec<T>), OutputError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| OutputError::io(path, "read the file", e))?;
    parse_npy(path, &bytes)
}

/// A `.npy` 2D array of any of the element types a camera or a renderer
/// writes (`<f4`, `<f8`, `<u2`, `|u1`), as f32: `(width, height, data,
/// integer_max)` with `integer_max` the largest value of an integer type
/// (65535 for uint16; `None` for floats). f64 values are rounded to f32.
pub fn read_npy_as_f32(
    path: impl AsRef<Path>,
) -> Result<(usize, usize, Vec<f32>, Option<f32>), OutputError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| OutputError::io(path, "read the file", e))?;
    // the header dict runs from byte 10 (12 in version 2) to its newline
    let header = bytes.get(10..).and_then(|h| {
        let end = h.iter().position(|&b| b == b'\n')?;
        std::str::from_utf8(&h[..end]).ok()
    });
    let descr = header
        .and_then(|h| dict_value(h, "descr"))
        .map(|d| d.trim_matches(|c| c == '\'' || c == '"').to_string())
        .unwrap_or_default();
    match descr.as_str() {
        "<f4" => parse_npy::<f32>(path, &bytes).map(|(w, h, d)| (w, h, d, None)),
        "<f8" => parse_npy::<f64>(path, &bytes)
            .map(|(w, h, d)| (w, h, d.into_iter().map(|v| v as f32).collect(), None)),
        "<u2" => parse_npy::<u16>(path, &bytes)
            .map(|(w, h, d)| (w, h, d.into_iter().map(f32::from).collect(), Some(65535.0))),
        "|u1" => parse_npy::<u8>(path, &bytes)
            .map(|(w, h, d)| (w, h, d.into_iter().map(f32::from).collect(), Some(255.0))),
        // not a .npy file, or no descr: the strict reader says which
        "" => parse_npy::<f32>(path, &bytes).map(|(w, h, d)| (w, h, d, None)),
        other => Err(OutputError::invalid(
            path,
            format!(
                "element type {other:?} is not supported: save the frame as float32 ('<f4'), \
                 float64 ('<f8'), uint16 ('<u2') or uint8 ('|u1'), little endian"
            ),
        )),
    }
}

/// The text of the value of `key` in a Python dict literal such as numpy's
/// header (values here contain no nested dicts; tuples are kept whole).
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let k1 = format!("'{key}'");
    let k2 = format!("\"{key}\"");
    let pos = header
        .find(&k1)
        .map(|p| p + k1.len())
        .or_else(|| header.find(&k2).map(|p| p + k2.len()))?;
    let rest = header[pos..].trim_start().strip_prefix(':')?.trim_start();
    let end = if rest.starts_with('(') {
        rest.find(')')? + 1
    } else {
        rest.find([',', '}']).unwrap_or(rest.len())
    };
    Some(rest[..end].trim())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bytes numpy writes for `np.save(f, np.array([[1, 2, 3], [4, 5, 6]], '<f4'))`,
    /// spelled out by hand: 10 prefix bytes + 59-character dict + 58 spaces + '\n'
    /// = 128 bytes of header, then six little-endian f32.
    fn expected_f4_2x3() -> Vec<u8> {
        let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
        assert_eq!(dict.len(), 59);
        let mut v = vec![0x93, b'N', b'U', b'M', b'P', b'Y', 1, 0, 118, 0];
        v.extend_from_slice(dict.as_bytes());
        v.extend_from_slice(&[b' '; 58]);
        v.push(b'\n');
        assert_eq!(v.len(), 128);
        // 1.0 = 0x3f800000, 2.0 = 0x40000000, 3.0 = 0x40400000,
        // 4.0 = 0x40800000, 5.0 = 0x40a00000, 6.0 = 0x40c00000.
        for hi in [
            [0x80, 0x3f],
            [0x00, 0x40],
            [0x40, 0x40],
            [0x80, 0x40],
            [0xa0, 0x40],
            [0xc0, 0x40],
        ] {
            v.extend_from_slice(&[0, 0, hi[0], hi[1]]);
        }
        v
    }

    #[test]
    fn f32_bytes_match_numpy_exactly() {
        let data = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(npy_bytes(3, 2, &data), expected_f4_2x3());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        write_npy(&path, 3, 2, &data).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), expected_f4_2x3());
        assert_eq!(read_npy::<f32>(&path).unwrap(), (3, 2, data.to_vec()));
    }

    #[test]
    fn u8_and_u16_bytes_by_hand() {
        // '|u1', shape (1, 2): the dict is 59 characters again.
        let got = npy_bytes(2, 1, &[7u8, 255]);
        assert_eq!(
            &got[..10],
            &[0x93, b'N', b'U', b'M', b'P', b'Y', 1, 0, 118, 0]
        );
        assert_eq!(
            &got[10..69],
            b"{'descr': '|u1', 'fortran_order': False, 'shape': (1, 2), }"
        );
        assert!(got[69..127].iter().all(|&b| b == b' '));
        assert_eq!(got[127], b'\n');
        assert_eq!(&got[128..], &[7, 255]);

        // '<u2', shape (12, 100): dict of 62 characters, still a 128-byte header.
        let data: Vec<u16> = (0..1200).map(|i| (i * 50) as u16).collect();
        let got = npy_bytes(100, 12, &data);
        assert_eq!(&got[8..10], &[118, 0]);
        assert_eq!(
            &got[10..72],
            b"{'descr': '<u2', 'fortran_order': False, 'shape': (12, 100), }"
        );
        assert_eq!(got.len(), 128 + 2400);
        // element 3 = 150 = 0x0096, little endian.
        assert_eq!(&got[128 + 6..128 + 8], &[0x96, 0x00]);
    }

    #[test]
    fn long_shapes_keep_the_128_byte_header() {
        // Dict of 82 characters, 21 - 13 = 8 spare spaces: 10 + 82 + 8 + 1 = 101
        // bytes, padded with 27 more spaces to 128.
        let bytes = npy_bytes::<f64>(123_456_789_012, 1_000_000_000_000, &[]);
        let dict =
            "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000, 123456789012), }";
        assert_eq!(dict.len(), 82);
        assert_eq!(bytes.len(), 128);
        assert_eq!(&bytes[8..10], &[118, 0]);
        assert_eq!(&bytes[10..92], dict.as_bytes());
        assert!(bytes[92..127].iter().all(|&b| b == b' '));
        assert_eq!(bytes[127], b'\n');
    }

    #[test]
    fn all_types_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path();
        write_npy(p.join("f8.npy"), 2, 2, &[1.5f64, -2.0, f64::MAX, 1e-300]).unwrap();
        assert_eq!(
            read_npy::<f64>(p.join("f8.npy")).unwrap(),
            (2, 2, vec![1.5, -2.0, f64::MAX, 1e-300])
        );
        write_npy(p.join("i4.npy"), 3, 1, &[-1i32, 0, i32::MAX]).unwrap();
        assert_eq!(
            read_npy::<i32>(p.join("i4.npy")).unwrap(),
            (3, 1, vec![-1, 0, i32::MAX])
        );
        let bytes = std::fs::read(p.join("i4.npy")).unwrap();
        assert_eq!(&bytes[128..132], &[0xff, 0xff, 0xff, 0xff]);
        assert_eq!(&bytes[136..140], &[0xff, 0xff, 0xff, 0x7f]);
        write_npy(p.join("u2.npy"), 1, 3, &[0u16, 1, 65535]).unwrap();
        assert_eq!(
            read_npy::<u16>(p.join("u2.npy")).unwrap(),
            (1, 3, vec![0, 1, 65535])
        );
        write_npy(p.join("u1.npy"), 2, 1, &[0u8, 200]).unwrap();
        assert_eq!(
            read_npy::<u8>(p.join("u1.npy")).unwrap(),
            (2, 1, vec![0, 200])
        );
    }

    #[test]
    fn reader_rejects_wrong_type_and_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        write_npy(&path, 3, 2, &[0.0f32; 6]).unwrap();
        let e = read_npy::<f64>(&path).unwrap_err().to_string();
        assert!(
            e.contains("a.npy") && e.contains("<f4") && e.contains("<f8"),
            "{e}"
        );
        let p = Path::new("x.npy");
        assert!(parse_npy::<f32>(p, b"not numpy at all").is_err());
        let mut truncated = expected_f4_2x3();
        truncated.pop();
        let e = parse_npy::<f32>(p, &truncated).unwrap_err().to_string();
        assert!(e.contains("23 data bytes"), "{e}");
        let mut f = expected_f4_2x3();
        let at = f.windows(5).position(|w| w == b"False").unwrap();
        f[at..at + 5].copy_from_slice(b"True ");
        assert!(parse_npy::<f32>(p, &f)
            .unwrap_err()
            .to_string()
            .contains("Fortran"));
    }

    #[test]
    fn writer_checks_dimensions() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.npy");
        let e = write_npy(&path, 4, 4, &[0u8; 15]).unwrap_err();
        assert!(matches!(
            e,
            OutputError::DimensionMismatch {
                len: 15,
                expected: 16,
                ..
            }
        ));
        assert!(e.to_string().contains("bad.npy"));
        assert!(!path.exists());
    }

    /// Load the file with numpy itself when it is installed.
    #[test]
    fn numpy_loads_the_file_if_available() {
        let have_numpy = std::process::Command::new("python3")
            .args(["-c", "import numpy"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if !have_numpy {
            println!("note: python3 with numpy not found; skipping the numpy cross-check");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let f4 = dir.path().join("f4.npy");
        let u2 = dir.path().join("u2.npy");
        write_npy(&f4, 3, 2, &[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.5]).unwrap();
        write_npy(&u2, 2, 2, &[1u16, 2, 3, 65535]).unwrap();
        let script = format!(
            "import numpy as np\n\
             a = np.load({:?})\n\
             assert a.dtype == np.float32 and a.shape == (2, 3), (a.dtype, a.shape)\n\
             assert a[1, 2] == 6.5 and a[0, 1] == 2.0\n\
             b = np.load({:?})\n\
             assert b.dtype == np.uint16 and b.shape == (2, 2)\n\
             assert b[1, 1] == 65535 and b[0, 1] == 2\n\
             print('ok')\n",
            f4.to_str().unwrap(),
            u2.to_str().unwrap()
        );
        let out = std::process::Command::new("python3")
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "numpy failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
