use super::*;
use crate::io::fields::PointData;

fn formats() -> Vec<VtuFormat> {
    let mut v = Vec::new();
    for encoding in [Encoding::Binary, Encoding::Base64, Encoding::Ascii] {
        for compress in [false, true] {
            v.push(VtuFormat {
                encoding,
                compress,
                float32: false,
            });
        }
    }
    v
}

/// Points with awkward values, a real field, a vector, narrow and wide integers.
fn sample(n: usize) -> PointData {
    let pts: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            [
                (i as f64 * 0.37).sin(),
                1e-300 * i as f64 + (i as f64).sqrt(),
            ]
        })
        .collect();
    let mut d = PointData::new(&pts);
    d.scalar("volume", (0..n).map(|i| 0.1 + i as f64 / 3.0).collect())
        .integer("kind", (0..n).map(|i| (i % 3) as i64))
        .integer("neighbours", (0..n).map(|i| 1000 + i as i64))
        .integer("wide", (0..n).map(|i| (i as i64) << 40))
        .vector("u", &pts);
    d.part_names = vec!["left <wall>".into(), "hole \"a\"".into()];
    d
}

#[test]
fn every_encoding_reads_back_to_the_last_bit() {
    // n above one compressed block (2^18 bytes = 32768 doubles) so blocks > 1
    for n in [0, 1, 5, 40_000] {
        let d = sample(n);
        for format in formats() {
            let bytes = to_vtu(&d, format);
            let vtu = Vtu::parse(&bytes, "a.vtu").unwrap_or_else(|e| panic!("{format:?}: {e}"));
            assert_eq!(vtu.number_of_points(), n);
            let pts = vtu.points().unwrap();
            let flat: Vec<f64> = d.points.iter().flatten().copied().collect();
            assert_eq!(pts, flat, "{format:?}");
            for f in &d.fields {
                let a = vtu.point_data(&f.name).unwrap().unwrap();
                assert_eq!(a.values, f.values, "{format:?} {}", f.name);
                assert_eq!((a.components, a.integer), (f.components, f.integer));
            }
            let names = vtu.field_data("boundary:").unwrap();
            assert_eq!(names[1].name, "boundary:hole \"a\"");
        }
    }
}

/// `float32`: points and real fields read back as the `f32` nearest each value (every
/// encoding), integers exact; the binary file holds about half the bytes of the `Float64` one.
#[test]
fn float32_reads_back_as_the_nearest_f32() {
    let d = sample(5000);
    let single = |v: &[f64]| -> Vec<f64> { v.iter().map(|&x| f64::from(x as f32)).collect() };
    for format in formats() {
        let format = VtuFormat {
            float32: true,
            ..format
        };
        let bytes = to_vtu(&d, format);
        let vtu = Vtu::parse(&bytes, "a.vtu").unwrap();
        let flat: Vec<f64> = d.points.iter().flatten().copied().collect();
        assert_eq!(vtu.points().unwrap(), single(&flat), "{format:?}");
        for f in &d.fields {
            let a = vtu.point_data(&f.name).unwrap().unwrap();
            let expected = if f.integer {
                f.values.clone()
            } else {
                single(&f.values)
            };
            assert_eq!(a.values, expected, "{format:?} {}", f.name);
        }
    }
    let size = |float32| {
        let format = VtuFormat {
            compress: false,
            float32,
            ..VtuFormat::default()
        };
        to_vtu(&d, format).len() as f64
    };
    let ratio = size(true) / size(false);
    assert!(ratio < 0.65, "Float32 file {ratio} of the Float64 one");
}

#[test]
fn integers_take_the_narrowest_type_and_binary_is_smaller() {
    let d = sample(1000);
    let text = String::from_utf8_lossy(&to_vtu(&d, VtuFormat::default())).into_owned();
    assert!(
        text.contains("type=\"UInt8\" Name=\"kind\""),
        "{}",
        &text[..2000]
    );
    assert!(text.contains("type=\"Int32\" Name=\"neighbours\""));
    assert!(text.contains("type=\"Int64\" Name=\"wide\""));
    let ascii = to_vtu(
        &d,
        VtuFormat {
            encoding: Encoding::Ascii,
            compress: false,
            float32: false,
        },
    )
    .len();
    let binary = to_vtu(
        &d,
        VtuFormat {
            encoding: Encoding::Binary,
            compress: false,
            float32: false,
        },
    )
    .len();
    assert!(
        3 * binary < 2 * ascii,
        "binary {binary} B vs ascii {ascii} B"
    );
}

/// meshio encodes an uncompressed array's header and data as one base64 string, and writes
/// `UInt32` headers by default.
#[test]
fn reads_meshio_style_base64_and_uint32_headers() {
    use base64::Engine;
    let e = base64::engine::general_purpose::STANDARD;
    let pts = [0.0f64, 0.0, 0.0, 1.0, 0.5, 0.0, 0.25, 2.0, 0.0];
    let data: Vec<u8> = pts.iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut joint = (data.len() as u32).to_le_bytes().to_vec();
    joint.extend_from_slice(&data);
    let kinds: Vec<u8> = [1i32, 0, 2].iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut k = (kinds.len() as u32).to_le_bytes().to_vec();
    k.extend_from_slice(&kinds);
    let file = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type='UnstructuredGrid' version='0.1' byte_order='LittleEndian'>\n<UnstructuredGrid><Piece NumberOfPoints='3' NumberOfCells='0'>\n<!-- written by hand -->\n<Points><DataArray type='Float64' NumberOfComponents='3' format='binary'>\n{}\n</DataArray></Points>\n<PointData><DataArray type='Int32' Name='kind' format='binary'>{}</DataArray></PointData>\n</Piece></UnstructuredGrid></VTKFile>",
        e.encode(&joint),
        e.encode(&k)
    );
    let vtu = Vtu::parse(file.as_bytes(), "m.vtu").unwrap();
    assert_eq!(vtu.points().unwrap(), pts);
    assert_eq!(
        vtu.point_data("kind").unwrap().unwrap().values,
        [1.0, 0.0, 2.0]
    );
    let csv = vtu_points_as_csv(file.as_bytes(), "m.vtu", 2).unwrap();
    assert_eq!(csv, "x,y,kind\n0e0,0e0,1\n1e0,5e-1,0\n2.5e-1,2e0,2\n");
}

#[test]
fn big_endian_files_are_swapped() {
    let mut raw = Vec::new();
    raw.extend_from_slice(&48u64.to_be_bytes());
    for v in [0.0f64, 0.0, 0.0, 1.0, 1.0, 0.0] {
        raw.extend_from_slice(&v.to_be_bytes());
    }
    let mut file = b"<VTKFile type=\"UnstructuredGrid\" byte_order=\"BigEndian\" header_type=\"UInt64\"><UnstructuredGrid><Piece NumberOfPoints=\"2\"><Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/></Points></Piece></UnstructuredGrid><AppendedData encoding=\"raw\">_".to_vec();
    file.extend_from_slice(&raw);
    file.extend_from_slice(b"</AppendedData></VTKFile>");
    let vtu = Vtu::parse(&file, "b.vtu").unwrap();
    assert_eq!(vtu.points().unwrap(), [0.0, 0.0, 0.0, 1.0, 1.0, 0.0]);
}

/// Every cut of a binary file, and corrupted bytes, give an error naming the file (and the
/// array once the XML is whole), never a panic or a wrong array.
#[test]
fn truncated_and_corrupt_binary_files_are_errors_naming_the_array() {
    let d = sample(300);
    for format in formats()
        .into_iter()
        .filter(|f| f.encoding != Encoding::Ascii)
    {
        let bytes = to_vtu(&d, format);
        let step = (bytes.len() / 97).max(1);
        for cut in (0..bytes.len() - 30).step_by(step) {
            let short = &bytes[..cut];
            let result = Vtu::parse(short, "cut.vtu").and_then(|v| {
                v.points()?;
                for f in &d.fields {
                    v.point_data(&f.name).transpose()?;
                }
                Ok(())
            });
            let e = result.expect_err(&format!("{format:?} cut at {cut} of {}", bytes.len()));
            assert!(e.to_string().contains("cut.vtu"), "{e}");
        }
        let appended = String::from_utf8_lossy(&bytes).find("_").unwrap();
        let text_end = bytes.len() - 40;
        for at in (appended + 1..text_end).step_by(step) {
            let mut bad = bytes.clone();
            bad[at] ^= 0x5a;
            if let Ok(v) = Vtu::parse(&bad, "x.vtu") {
                let _ = v.points();
                let _ = v.point_data("volume");
            }
        }
    }
    // bytes missing from the middle of the appended data: the arrays from there on are
    // corrupt, and the first of them read is named
    let mut bytes = to_vtu(
        &d,
        VtuFormat {
            encoding: Encoding::Binary,
            compress: true,
            float32: false,
        },
    );
    let middle = bytes.len() / 2;
    bytes.drain(middle..middle + 100);
    let v = Vtu::parse(&bytes, "cut.vtu").unwrap();
    let e = d
        .fields
        .iter()
        .find_map(|f| v.point_data(&f.name).unwrap().err());
    let e = e.unwrap_or_else(|| v.points().unwrap_err()).to_string();
    assert!(e.contains("cut.vtu: array `"), "{e}");
}

#[test]
fn refusals_name_what_is_wrong() {
    let d = sample(3);
    let text = String::from_utf8(to_vtu(
        &d,
        VtuFormat {
            encoding: Encoding::Ascii,
            compress: false,
            float32: false,
        },
    ))
    .unwrap();
    let cases = [
        (
            text.replace("UnstructuredGrid\" version", "PolyData\" version"),
            "not a VTK unstructured grid",
        ),
        (
            text.replace(
                "type=\"Float64\" NumberOfComponents=\"3\" format",
                "type=\"Bits\" NumberOfComponents=\"3\" format",
            ),
            "`Bits` is not a number type",
        ),
        (
            text.replace(
                "header_type=\"UInt64\"",
                "header_type=\"UInt64\" compressor=\"vtkLZ4DataCompressor\"",
            ),
            "vtkLZ4DataCompressor",
        ),
        (
            text.replace("<Piece", "<Piece NumberOfPoints=\"1\"/><Piece"),
            "2 pieces",
        ),
        (
            text.replace(
                "Name=\"kind\" format=\"ascii\"",
                "Name=\"kind\" format=\"appended\" offset=\"0\"",
            ),
            "no <AppendedData>",
        ),
    ];
    for (file, message) in cases {
        let e = Vtu::parse(file.as_bytes(), "r.vtu").and_then(|v| v.points().map(|_| ()));
        let e = e.unwrap_err().to_string();
        assert!(e.contains(message) && e.contains("r.vtu"), "{e}");
    }
    let three = text.replacen("NumberOfPoints=\"3\"", "NumberOfPoints=\"4\"", 1);
    let e = Vtu::parse(three.as_bytes(), "r.vtu")
        .unwrap()
        .points()
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("array `Points`: 9 values for 4 tuples"),
        "{e}"
    );
}

#[test]
fn vtu_round_trips_points_volume_and_kind() {
    let mut d = PointData::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 0.25]]);
    d.scalar("volume", vec![0.1, 0.1, 0.1, 0.1, 0.6])
        .integer("kind", [1, 1, 1, 1, 0]);
    for format in formats() {
        let bytes = to_vtu(&d, format);
        let f = crate::io::csv::read_points_str::<2>(
            &vtu_points_as_csv(&bytes, "a.vtu", 2).unwrap(),
            "a.vtu",
            1.3,
        )
        .unwrap();
        assert_eq!(f.cloud.positions[4], [0.5, 0.25]);
        assert_eq!(f.cloud.volumes[4], 0.6);
        assert_eq!(f.cloud.interior(), vec![4]);
    }
}

#[test]
fn the_pvtu_declares_each_array_of_the_pieces_and_lists_them() {
    let mut data = PointData::new(&[[0.0, 1.0], [2.0, 3.0]]);
    data.scalar("pressure", vec![1.0, 2.0]);
    data.vector("velocity", &[[1.0, 0.0], [0.0, 1.0]]);
    data.integer("rank", [0, 1]);
    let pieces = ["a_0000.vtu".to_string(), "a&b.vtu".to_string()];
    let text = to_pvtu(&data, &pieces, VtuFormat::default());
    for needle in [
        "type=\"PUnstructuredGrid\"",
        "<PDataArray type=\"Float64\" Name=\"pressure\"/>",
        "<PDataArray type=\"Float64\" Name=\"velocity\" NumberOfComponents=\"3\"/>",
        "<PDataArray type=\"UInt8\" Name=\"rank\"/>",
        "<PPoints>\n      <PDataArray type=\"Float64\" NumberOfComponents=\"3\"/>",
        "Name=\"connectivity\"",
        "<Piece Source=\"a_0000.vtu\"/>",
        "<Piece Source=\"a&amp;b.vtu\"/>",
    ] {
        assert!(text.contains(needle), "{needle} missing from\n{text}");
    }
    // the declared types are those the piece itself is written with
    let piece = String::from_utf8_lossy(&to_vtu(&data, VtuFormat::default())).into_owned();
    assert!(piece.contains("type=\"UInt8\" Name=\"rank\""));
}
