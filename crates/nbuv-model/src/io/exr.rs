//! 32-bit float OpenEXR files: one grey channel ("Y") or several named
//! channels in one file. Lossless ZIP compression, scan lines top to bottom.

use std::path::Path;

use ::exr::prelude::{
    read, AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes,
    ReadChannels, ReadLayers, SmallVec, WritableImage,
};

use super::{check_dimensions, OutputError};

/// Channel name of single-channel files: viewers show "Y" as grey.
pub const GREY_CHANNEL: &str = "Y";

/// Write a single-channel 32-bit float image (channel "Y") of `width` x
/// `height` samples, row-major, row 0 at the top.
pub fn write_exr_f32(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    data: &[f32],
) -> Result<(), OutputError> {
    write_exr_layers(path, width, height, &[(GREY_CHANNEL, data)])
}

/// Write several named 32-bit float channels of the same `width` x `height`
/// into one file (each row-major, row 0 at the top). Names must be non-empty
/// and distinct; the file stores them in alphabetical order, as OpenEXR
/// requires.
pub fn write_exr_layers(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    channels: &[(&str, &[f32])],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    if channels.is_empty() {
        return Err(OutputError::invalid(path, "no channels to write"));
    }
    for (i, (name, data)) in channels.iter().enumerate() {
        if name.is_empty() {
            return Err(OutputError::invalid(
                path,
                format!("channel {i} has an empty name"),
            ));
        }
        if channels[..i].iter().any(|(other, _)| other == name) {
            return Err(OutputError::invalid(
                path,
                format!("channel {name:?} appears twice"),
            ));
        }
        check_dimensions(
            path,
            &format!("channel {name:?}"),
            width,
            height,
            1,
            data.len(),
        )?;
    }
    let list: Vec<AnyChannel<FlatSamples>> = channels
        .iter()
        .map(|(name, data)| AnyChannel::new(*name, FlatSamples::F32(data.to_vec())))
        .collect();
    let layer = Layer::new(
        (width, height),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(list)),
    );
    Image::from_layer(layer)
        .write()
        .to_file(path)
        .map_err(|source| OutputError::Exr {
            path: path.to_path_buf(),
            action: "writing",
            source,
        })
}

/// Read all channels of the first layer as f32: `(width, height, [(name,
/// samples)])`, channels in the file's (alphabetical) order, samples
/// row-major with row 0 at the top.
#[allow(clippy::type_complexity)]
pub fn read_exr_layers(
    path: impl AsRef<Path>,
) -> Result<(usize, usize, Vec<(String, Vec<f32>)>), OutputError> {
    let path = path.as_ref();
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|source| OutputError::Exr {
            path: path.to_path_buf(),
            action: "reading",
            source,
        })?;
    let layer = image.layer_data;
    let (width, height) = (layer.size.width(), layer.size.height());
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    Ok((width, height, channels))
}

/// Read a single-channel image: the channel "Y", or the only channel of a
/// file with one channel. Returns `(width, height, samples)`.
pub fn read_exr_f32(path: impl AsRef<Path>) -> Result<(usize, usize, Vec<f32>), OutputError> {
    let path = path.as_ref();
    let (width, height, mut channels) = read_exr_layers(path)?;
    let index = match channels.iter().position(|(name, _)| name == GREY_CHANNEL) {
        Some(i) => i,
        None if channels.len() == 1 => 0,
        None => {
            let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
            return Err(OutputError::invalid(
                path,
                format!("no channel {GREY_CHANNEL:?} among {names:?}"),
            ));
        }
    };
    let (_, data) = channels.swap_remove(index);
    Ok((width, height, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_channel_round_trip_is_exact_and_top_down() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("grey.exr");
        // 3 x 2: the first row is 0, 1, 2 and the second 10, 11, 12.
        let data = [0.0f32, 1.0, 2.0, 10.0, 11.0, -12.5e-7];
        write_exr_f32(&path, 3, 2, &data).unwrap();
        let (w, h, back) = read_exr_f32(&path).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(back, data);
        let (_, _, channels) = read_exr_layers(&path).unwrap();
        assert_eq!(channels.len(), 1);
        assert_eq!(channels[0].0, "Y");
    }

    #[test]
    fn non_finite_values_survive() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nan.exr");
        let data = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3.5];
        write_exr_f32(&path, 2, 2, &data).unwrap();
        let (_, _, back) = read_exr_f32(&path).unwrap();
        assert!(back[0].is_nan());
        assert_eq!(back[1], f32::INFINITY);
        assert_eq!(back[2], f32::NEG_INFINITY);
        assert_eq!(back[3], 3.5);
    }

    #[test]
    fn several_named_channels_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("maps.exr");
        let e: Vec<f32> = (0..20).map(|i| i as f32 * 0.25).collect();
        let b: Vec<f32> = (0..20).map(|i| 100.0 - i as f32).collect();
        let rho: Vec<f32> = (0..20).map(|i| (i % 7) as f32 / 7.0).collect();
        write_exr_layers(&path, 5, 4, &[("rho", &rho), ("E", &e), ("B", &b)]).unwrap();
        let (w, h, channels) = read_exr_layers(&path).unwrap();
        assert_eq!((w, h), (5, 4));
        let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
        // Stored alphabetically (upper case sorts before lower case).
        assert_eq!(names, ["B", "E", "rho"]);
        assert_eq!(channels[0].1, b);
        assert_eq!(channels[1].1, e);
        assert_eq!(channels[2].1, rho);
        // Without a "Y" channel and with several channels there is no grey image.
        let err = read_exr_f32(&path).unwrap_err().to_string();
        assert!(err.contains("maps.exr") && err.contains("\"Y\""), "{err}");
    }

    #[test]
    fn rejects_bad_sizes_and_names() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.exr");
        let err = write_exr_f32(&path, 3, 3, &[0.0; 8]).unwrap_err();
        assert!(
            matches!(
                err,
                OutputError::DimensionMismatch {
                    len: 8,
                    expected: 9,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("bad.exr"));
        assert!(!path.exists(), "nothing written on error");
        let a = [0.0f32; 4];
        let short = [0.0f32; 3];
        let err = write_exr_layers(&path, 2, 2, &[("a", &a), ("b", &short)]).unwrap_err();
        assert!(err.to_string().contains("\"b\""), "{err}");
        assert!(write_exr_layers(&path, 2, 2, &[("a", &a), ("a", &a)]).is_err());
        assert!(write_exr_layers(&path, 2, 2, &[("", &a)]).is_err());
        assert!(write_exr_layers(&path, 2, 2, &[]).is_err());
        assert!(write_exr_f32(&path, 0, 0, &[]).is_err());
    }

    #[test]
    fn unwritable_path_is_named() {
        let err = write_exr_f32("/nonexistent-dir-nbuv/x.exr", 1, 1, &[1.0]).unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent-dir-nbuv/x.exr"),
            "{err}"
        );
        let err = read_exr_f32("/nonexistent-dir-nbuv/y.exr").unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent-dir-nbuv/y.exr"),
            "{err}"
        );
    }
}
