//! What is wrong with a body item `ply-rs-bw` refused, said in terms of the
//! element, item and property.
//!
//! The crate reports an ASCII line as "Couldn't read element line" with the
//! line and the grammar's or `FromStr`'s error, and a binary item as
//! "Unexpected end of file while reading binary element" with no byte
//! offset or property. These functions run on the error path only: they walk
//! the item again against the element's properties and name the first
//! property that is missing, is not a number of its type, or does not fit
//! in the bytes left. When they find nothing the crate's own message is
//! kept.

use ply_rs_bw::ply::{ElementDef, PropertyType, ScalarType};

fn type_name(t: &ScalarType) -> &'static str {
    match t {
        ScalarType::Char => "char",
        ScalarType::UChar => "uchar",
        ScalarType::Short => "short",
        ScalarType::UShort => "ushort",
        ScalarType::Int => "int",
        ScalarType::UInt => "uint",
        ScalarType::Float => "float",
        ScalarType::Double => "double",
    }
}

pub(super) fn size(t: &ScalarType) -> usize {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// A decimal number as the crate's ASCII grammar reads it:
/// `[+-]?digits(.digits)?([eE][+-]?digits)?`.
fn is_plain_number(tok: &str) -> bool {
    let b = tok.as_bytes();
    let mut i = usize::from(matches!(b.first(), Some(b'+' | b'-')));
    let digits = |i: &mut usize| {
        let s = *i;
        while b.get(*i).is_some_and(u8::is_ascii_digit) {
            *i += 1;
        }
        *i > s
    };
    if !digits(&mut i) {
        return false;
    }
    if b.get(i) == Some(&b'.') {
        i += 1;
        if !digits(&mut i) {
            return false;
        }
    }
    if matches!(b.get(i), Some(b'e' | b'E')) {
        i += 1;
        i += usize::from(matches!(b.get(i), Some(b'+' | b'-')));
        if !digits(&mut i) {
            return false;
        }
    }
    i == b.len()
}

/// Why `tok` is not a value of type `t`, if it is not.
fn bad_value(tok: &str, t: &ScalarType) -> Option<String> {
    let fits = match t {
        ScalarType::Char => tok.parse::<i8>().is_ok(),
        ScalarType::UChar => tok.parse::<u8>().is_ok(),
        ScalarType::Short => tok.parse::<i16>().is_ok(),
        ScalarType::UShort => tok.parse::<u16>().is_ok(),
        ScalarType::Int => tok.parse::<i32>().is_ok(),
        ScalarType::UInt => tok.parse::<u32>().is_ok(),
        ScalarType::Float | ScalarType::Double => {
            return match tok.parse::<f64>() {
                Err(_) => Some(format!("{tok:?} is not a number")),
                Ok(v) if !v.is_finite() => Some(format!("{tok:?} is not finite")),
                Ok(_) if !is_plain_number(tok) => Some(format!(
                    "{tok:?} is not a plain decimal number (digits, '.', exponent)"
                )),
                Ok(_) => None,
            };
        }
    };
    if fits {
        None
    } else if tok.parse::<i64>().is_ok() {
        Some(format!("{tok:?} does not fit in a {}", type_name(t)))
    } else {
        Some(format!("{tok:?} is not an integer"))
    }
}

/// What is wrong with the ASCII `line` as item `index` of `el`.
pub(super) fn ascii_line(line: &str, el: &ElementDef, index: usize) -> Option<String> {
    let mut toks = line.split_whitespace();
    let ctx = format!("element {:?} item {index}", el.name);
    for p in el.properties.values() {
        let (count_ty, item_ty) = match &p.data_type {
            PropertyType::Scalar(t) => (None, t),
            PropertyType::List(c, t) => (Some(c), t),
        };
        let mut next = |what: &str, t: &ScalarType| match toks.next() {
            None => Err(format!(
                "{ctx}: the line ends before property {}{what}",
                p.name
            )),
            Some(tok) => match bad_value(tok, t) {
                Some(m) => Err(format!("{ctx}: property {}{what}: {m}", p.name)),
                None => Ok(tok),
            },
        };
        let n = match count_ty {
            None => {
                if let Err(m) = next("", item_ty) {
                    return Some(m);
                }
                continue;
            }
            Some(c) => match next(" (its count)", c) {
                Err(m) => return Some(m),
                Ok(tok) => match tok.parse::<i64>() {
                    Ok(n) if n < 0 => {
                        return Some(format!("{ctx}: list {} has negative length {n}", p.name))
                    }
                    Ok(n) => n,
                    Err(_) => return None,
                },
            },
        };
        for _ in 0..n {
            if let Err(m) = next("", item_ty) {
                return Some(m);
            }
        }
    }
    toks.next().map(|tok| {
        format!("{ctx}: unexpected extra value {tok:?} (more values than the header declares)")
    })
}

/// An integer of type `t` at the start of `b`, if there are enough bytes.
fn int_at(b: &[u8], t: &ScalarType, big: bool) -> Option<i64> {
    let get = |n: usize| -> Option<[u8; 8]> {
        let mut a = [0u8; 8];
        let s = b.get(..n)?;
        if big {
            a[8 - n..].copy_from_slice(s);
            a[..8 - n].fill(if t_signed(t) && s[0] & 0x80 != 0 {
                0xff
            } else {
                0
            });
            Some(a)
        } else {
            a[..n].copy_from_slice(s);
            a[n..].fill(if t_signed(t) && s[n - 1] & 0x80 != 0 {
                0xff
            } else {
                0
            });
            Some(a)
        }
    };
    let a = get(size(t))?;
    Some(if big {
        i64::from_be_bytes(a)
    } else {
        i64::from_le_bytes(a)
    })
}

fn t_signed(t: &ScalarType) -> bool {
    matches!(t, ScalarType::Char | ScalarType::Short | ScalarType::Int)
}

/// What is wrong with binary item `index` of `el` starting at `data[0]`:
/// the message and the byte (relative to `data`) where it goes wrong.
pub(super) fn binary_item(
    data: &[u8],
    el: &ElementDef,
    index: usize,
    big: bool,
) -> Option<(usize, String)> {
    let ctx = format!("element {:?} item {index}", el.name);
    let mut pos = 0usize;
    let left = |pos: usize| data.len().saturating_sub(pos);
    for p in el.properties.values() {
        match &p.data_type {
            PropertyType::Scalar(t) => {
                if left(pos) < size(t) {
                    return Some((
                        pos,
                        format!(
                            "file truncated: {ctx}, property {} needs {} bytes, {} left",
                            p.name,
                            size(t),
                            left(pos)
                        ),
                    ));
                }
                pos += size(t);
            }
            PropertyType::List(c, t) => {
                let Some(n) = int_at(&data[pos.min(data.len())..], c, big) else {
                    return Some((
                        pos,
                        format!(
                            "file truncated: {ctx}, the count of list {} needs {} bytes, {} left",
                            p.name,
                            size(c),
                            left(pos)
                        ),
                    ));
                };
                if n < 0 {
                    return Some((
                        pos,
                        format!("{ctx}: list {} has negative length {n}", p.name),
                    ));
                }
                pos += size(c);
                let need = (n as u64).saturating_mul(size(t) as u64);
                if need > left(pos) as u64 {
                    return Some((
                        pos,
                        format!(
                            "file truncated: {ctx}, list {} of {n} values needs {need} bytes, {} left",
                            p.name,
                            left(pos)
                        ),
                    ));
                }
                pos += need as usize;
            }
        }
    }
    None
}
