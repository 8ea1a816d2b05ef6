//! NumPy's `.npy` format (version 1.0 to 3.0), for score and embedding arrays that the SCIZOR
//! reference and external model runners write with `np.save`. Bytes in, bytes out: callers do
//! the file I/O and name the file in errors.

/// A little-endian float64 array in NPY format 1.0 of the given shape (C order).
pub fn write(values: &[f64], shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut out = preamble("<f8", &shape_text);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Magic, version 1.0, header length and the header dict, padded with spaces and a newline to a
/// multiple of 64 bytes as numpy writes it.
fn preamble(descr: &str, shape_text: &str) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out
}

/// A float64 or float32 array (C order, little-endian) as its shape and values in f64; an
/// error names `file`, the bytes' origin.
pub fn read(file: &std::path::Path, bytes: &[u8]) -> Result<(Vec<usize>, Vec<f64>), crate::DriverError> {
    parse(bytes).map_err(|message| crate::DriverError::new(file, message))
}

fn parse(bytes: &[u8]) -> Result<(Vec<usize>, Vec<f64>), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an NPY file".into());
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize, 12),
        v => return Err(format!("NPY version {v} is not supported")),
    };
    let header =
        bytes.get(start..start + header_len).and_then(|h| std::str::from_utf8(h).ok()).ok_or("truncated NPY header")?;
    let descr = field(header, "descr").ok_or("NPY header without descr")?;
    if field(header, "fortran_order").is_some_and(|f| f.starts_with("True")) {
        return Err("Fortran-ordered arrays are not supported".into());
    }
    let shape = field(header, "shape").ok_or("NPY header without shape")?;
    let dims: Vec<usize> = shape
        .trim_start_matches('(')
        .split(')')
        .next()
        .unwrap_or("")
        .split(',')
        .filter(|d| !d.trim().is_empty())
        .map(|d| d.trim().parse().map_err(|_| format!("bad shape {shape}")))
        .collect::<Result<_, _>>()?;
    let count: usize = dims.iter().product();
    let data = &bytes[start + header_len..];
    let descr = descr.trim_start_matches(['\'', '"']).split(['\'', '"']).next().unwrap_or("");
    let width = match descr {
        "<f8" => 8,
        "<f4" => 4,
        other => return Err(format!("dtype {other}: expected float64 (<f8) or float32 (<f4)")),
    };
    if data.len() != count * width {
        return Err(format!("{count} values need {} bytes, the file holds {}", count * width, data.len()));
    }
    let values = data
        .chunks_exact(width)
        .map(|c| {
            if width == 8 {
                f64::from_le_bytes(c.try_into().expect("8"))
            } else {
                f32::from_le_bytes(c.try_into().expect("4")) as f64
            }
        })
        .collect();
    Ok((dims, values))
}

/// The text after `'name':` in an NPY header dict.
fn field<'a>(header: &'a str, name: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{name}'"))?;
    let rest = &header[at + name.len() + 2..];
    Some(rest.trim_start().strip_prefix(':')?.trim_start())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn round_trips_one_and_two_dimensions() {
        let values = [1.5, -2.0, f64::NAN, 4.25, 0.0, 7.0];
        for shape in [vec![6], vec![2, 3]] {
            let bytes = write(&values, &shape);
            assert_eq!((bytes.len() - values.len() * 8) % 64, 0, "header padded to 64 bytes");
            let (dims, back) = read(Path::new("a.npy"), &bytes).unwrap();
            assert_eq!(dims, shape);
            assert_eq!(back[..2], values[..2]);
            assert!(back[2].is_nan());
            assert_eq!(back[3..], values[3..]);
        }
    }

    #[test]
    fn reads_float32_and_refuses_other_dtypes_and_short_data() {
        // np.save(f, np.array([[1, 2], [3, 4]], dtype='<f4')) as numpy 2 writes it.
        let mut bytes = preamble("<f4", "(2, 2)");
        for v in [1f32, 2.0, 3.0, 4.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(read(Path::new("a.npy"), &bytes).unwrap(), (vec![2, 2], vec![1.0, 2.0, 3.0, 4.0]));
        let short = &bytes[..bytes.len() - 1];
        assert!(read(Path::new("a.npy"), short).unwrap_err().message.contains("4 values need 16 bytes"));
        let mut int = bytes.clone();
        let at = int.windows(3).position(|w| w == b"<f4").unwrap();
        int[at + 1] = b'i';
        assert!(read(Path::new("a.npy"), &int).unwrap_err().message.contains("dtype <i4"));
        assert_eq!(read(Path::new("a.npy"), b"hello world").unwrap_err().message, "not an NPY file");
    }
}
