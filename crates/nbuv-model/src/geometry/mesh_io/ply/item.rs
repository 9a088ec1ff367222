//! One PLY element item as `ply-rs-bw` fills it: the values the mesh needs
//! (coordinates, texture coordinates, the vertex index and `texcoord`
//! lists), every other property ignored.

use ply_rs_bw::ply::{BeginList, PropertyAccess, PropertyAccessResult};

/// Names of per-vertex texture coordinates that PLY writers use, in the
/// order they are tried: `u v`, `s t`, `texture_u texture_v`,
/// `texture_s texture_t`.
pub(super) const VERTEX_UV_NAMES: [[&str; 2]; 4] = [
    ["u", "v"],
    ["s", "t"],
    ["texture_u", "texture_v"],
    ["texture_s", "texture_t"],
];

/// The values of one item that the mesh uses.
#[derive(Debug, Default)]
pub(super) struct Item {
    pub xyz: [f64; 3],
    /// Texture coordinates by [`VERTEX_UV_NAMES`] (flattened).
    pub uv: [f64; 8],
    /// The vertex index list, by item type (`int` and `uint` are filled in
    /// place; the other integer types are converted).
    pub indices_i32: Vec<i32>,
    pub indices_u32: Vec<u32>,
    pub indices_other: Vec<i64>,
    pub texcoord: Vec<f64>,
    /// Values in lists, for the count of values on an ASCII line.
    pub list_values: usize,
}

fn is_indices(name: &str) -> bool {
    name == "vertex_indices" || name == "vertex_index"
}

impl Item {
    /// The vertex index list, whatever its item type.
    pub fn polygon(&self, out: &mut Vec<i64>) {
        out.clear();
        out.extend(self.indices_i32.iter().map(|&i| i64::from(i)));
        out.extend(self.indices_u32.iter().map(|&i| i64::from(i)));
        out.extend_from_slice(&self.indices_other);
    }

    fn scalar(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        let slot = match name {
            "x" => &mut self.xyz[0],
            "y" => &mut self.xyz[1],
            "z" => &mut self.xyz[2],
            _ => match VERTEX_UV_NAMES
                .as_flattened()
                .iter()
                .position(|n| *n == name)
            {
                Some(k) => &mut self.uv[k],
                None => return PropertyAccessResult::Ignored,
            },
        };
        *slot = value;
        PropertyAccessResult::Set
    }

    fn int_list(&mut self, name: &str, values: impl Iterator<Item = i64>) -> PropertyAccessResult {
        if is_indices(name) {
            self.indices_other.extend(values);
            PropertyAccessResult::Set
        } else {
            PropertyAccessResult::Ignored
        }
    }

    fn float_list(
        &mut self,
        name: &str,
        values: impl Iterator<Item = f64>,
    ) -> PropertyAccessResult {
        if name == "texcoord" {
            self.texcoord.extend(values);
            PropertyAccessResult::Set
        } else {
            PropertyAccessResult::Ignored
        }
    }
}

macro_rules! scalars {
    ($($f:ident: $t:ty),*) => {$(
        fn $f(&mut self, name: &str, value: $t) -> PropertyAccessResult {
            self.scalar(name, f64::from(value))
        }
    )*};
}

macro_rules! lists {
    ($($begin:ident, $set:ident: $t:ty => $kind:ident),*) => {$(
        fn $begin(&mut self, _name: &str, len: usize) -> BeginList<'_, $t> {
            self.list_values += len;
            BeginList::UseSetter
        }
        fn $set(&mut self, name: &str, values: Vec<$t>) -> PropertyAccessResult {
            lists!(@ $kind self, name, values)
        }
    )*};
    (@ int $s:ident, $name:ident, $values:ident) => {
        $s.int_list($name, $values.into_iter().map(i64::from))
    };
    (@ float $s:ident, $name:ident, $values:ident) => {
        $s.float_list($name, $values.into_iter().map(f64::from))
    };
}

impl PropertyAccess for Item {
    fn new() -> Self {
        Item::default()
    }

    scalars!(set_char: i8, set_uchar: u8, set_short: i16, set_ushort: u16,
        set_int: i32, set_uint: u32, set_float: f32, set_double: f64);

    lists!(begin_list_char, set_list_char: i8 => int,
        begin_list_uchar, set_list_uchar: u8 => int,
        begin_list_short, set_list_short: i16 => int,
        begin_list_ushort, set_list_ushort: u16 => int,
        begin_list_float, set_list_float: f32 => float,
        begin_list_double, set_list_double: f64 => float);

    fn begin_list_int(&mut self, name: &str, len: usize) -> BeginList<'_, i32> {
        self.list_values += len;
        if is_indices(name) {
            BeginList::Fill(&mut self.indices_i32)
        } else {
            BeginList::UseSetter
        }
    }

    fn set_list_int(&mut self, _name: &str, _values: Vec<i32>) -> PropertyAccessResult {
        PropertyAccessResult::Ignored
    }

    fn begin_list_uint(&mut self, name: &str, len: usize) -> BeginList<'_, u32> {
        self.list_values += len;
        if is_indices(name) {
            BeginList::Fill(&mut self.indices_u32)
        } else {
            BeginList::UseSetter
        }
    }

    fn set_list_uint(&mut self, _name: &str, _values: Vec<u32>) -> PropertyAccessResult {
        PropertyAccessResult::Ignored
    }
}
