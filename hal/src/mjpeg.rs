//! MJPEG frames to RGB. Many USB cameras send baseline JPEGs without the Huffman tables (the
//! Motion-JPEG convention: the decoder is expected to know them); those get the JPEG standard's
//! Annex K example tables (K.3-K.6), inserted as a DHT segment before decoding.

/// Table class/id, 16 code-length counts, values: Annex K tables K.3 (DC luma), K.4 (DC chroma),
/// K.5 (AC luma), K.6 (AC chroma).
const DC_COUNTS_LUMA: [u8; 16] = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0];
const DC_COUNTS_CHROMA: [u8; 16] = [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0];
const DC_VALUES: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
const AC_COUNTS_LUMA: [u8; 16] = [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7D];
const AC_VALUES_LUMA: [u8; 162] = [
    0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61, 0x07, 0x22, 0x71, 0x14,
    0x32, 0x81, 0x91, 0xA1, 0x08, 0x23, 0x42, 0xB1, 0xC1, 0x15, 0x52, 0xD1, 0xF0, 0x24, 0x33, 0x62, 0x72, 0x82, 0x09,
    0x0A, 0x16, 0x17, 0x18, 0x19, 0x1A, 0x25, 0x26, 0x27, 0x28, 0x29, 0x2A, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3A,
    0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4A, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5A, 0x63, 0x64, 0x65,
    0x66, 0x67, 0x68, 0x69, 0x6A, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7A, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88,
    0x89, 0x8A, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9A, 0xA2, 0xA3, 0xA4, 0xA5, 0xA6, 0xA7, 0xA8, 0xA9,
    0xAA, 0xB2, 0xB3, 0xB4, 0xB5, 0xB6, 0xB7, 0xB8, 0xB9, 0xBA, 0xC2, 0xC3, 0xC4, 0xC5, 0xC6, 0xC7, 0xC8, 0xC9, 0xCA,
    0xD2, 0xD3, 0xD4, 0xD5, 0xD6, 0xD7, 0xD8, 0xD9, 0xDA, 0xE1, 0xE2, 0xE3, 0xE4, 0xE5, 0xE6, 0xE7, 0xE8, 0xE9, 0xEA,
    0xF1, 0xF2, 0xF3, 0xF4, 0xF5, 0xF6, 0xF7, 0xF8, 0xF9, 0xFA,
];
const AC_COUNTS_CHROMA: [u8; 16] = [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77];
const AC_VALUES_CHROMA: [u8; 162] = [
    0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71, 0x13, 0x22, 0x32,
    0x81, 0x08, 0x14, 0x42, 0x91, 0xA1, 0xB1, 0xC1, 0x09, 0x23, 0x33, 0x52, 0xF0, 0x15, 0x62, 0x72, 0xD1, 0x0A, 0x16,
    0x24, 0x34, 0xE1, 0x25, 0xF1, 0x17, 0x18, 0x19, 0x1A, 0x26, 0x27, 0x28, 0x29, 0x2A, 0x35, 0x36, 0x37, 0x38, 0x39,
    0x3A, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4A, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5A, 0x63, 0x64,
    0x65, 0x66, 0x67, 0x68, 0x69, 0x6A, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7A, 0x82, 0x83, 0x84, 0x85, 0x86,
    0x87, 0x88, 0x89, 0x8A, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9A, 0xA2, 0xA3, 0xA4, 0xA5, 0xA6, 0xA7,
    0xA8, 0xA9, 0xAA, 0xB2, 0xB3, 0xB4, 0xB5, 0xB6, 0xB7, 0xB8, 0xB9, 0xBA, 0xC2, 0xC3, 0xC4, 0xC5, 0xC6, 0xC7, 0xC8,
    0xC9, 0xCA, 0xD2, 0xD3, 0xD4, 0xD5, 0xD6, 0xD7, 0xD8, 0xD9, 0xDA, 0xE2, 0xE3, 0xE4, 0xE5, 0xE6, 0xE7, 0xE8, 0xE9,
    0xEA, 0xF2, 0xF3, 0xF4, 0xF5, 0xF6, 0xF7, 0xF8, 0xF9, 0xFA,
];

/// The DHT segment (marker included) with the four Annex K tables.
pub fn annex_k_dht() -> Vec<u8> {
    let tables: [(u8, &[u8; 16], &[u8]); 4] = [
        (0x00, &DC_COUNTS_LUMA, &DC_VALUES),
        (0x01, &DC_COUNTS_CHROMA, &DC_VALUES),
        (0x10, &AC_COUNTS_LUMA, &AC_VALUES_LUMA),
        (0x11, &AC_COUNTS_CHROMA, &AC_VALUES_CHROMA),
    ];
    let body: usize = tables.iter().map(|(_, c, v)| 1 + c.len() + v.len()).sum();
    let mut seg = vec![0xFF, 0xC4];
    seg.extend_from_slice(&((body + 2) as u16).to_be_bytes());
    for (class_id, counts, values) in tables {
        debug_assert_eq!(counts.iter().map(|&c| usize::from(c)).sum::<usize>(), values.len());
        seg.push(class_id);
        seg.extend_from_slice(counts);
        seg.extend_from_slice(values);
    }
    seg
}

/// Whether the JPEG's header (up to the first SOS) has a DHT segment; `Err` if the header is
/// not a well-formed marker sequence.
pub fn has_huffman_tables(jpeg: &[u8]) -> Result<bool, String> {
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return Err(format!("not a JPEG: {} bytes, no SOI marker at the start", jpeg.len()));
    }
    let mut i = 2;
    while i + 4 <= jpeg.len() {
        if jpeg[i] != 0xFF {
            return Err(format!("JPEG header: byte {i} is 0x{:02X}, expected a marker", jpeg[i]));
        }
        let marker = jpeg[i + 1];
        if marker == 0xFF {
            i += 1; // fill byte
            continue;
        }
        match marker {
            0xC4 => return Ok(true),
            0xDA => return Ok(false),
            _ => {}
        }
        let len = usize::from(u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]));
        if len < 2 {
            return Err(format!("JPEG header: segment 0xFF{marker:02X} at byte {i} has length {len}"));
        }
        i += 2 + len;
    }
    Err(format!("JPEG header: {} bytes end before the start of scan", jpeg.len()))
}

/// Decodes one MJPEG frame of the expected size into packed RGB.
pub fn decode_into(jpeg: &[u8], width: u32, height: u32, rgb: &mut [u8]) -> Result<(), String> {
    let patched;
    let data = if has_huffman_tables(jpeg)? {
        jpeg
    } else {
        let mut v = Vec::with_capacity(jpeg.len() + 432);
        v.extend_from_slice(&jpeg[..2]);
        v.extend_from_slice(&annex_k_dht());
        v.extend_from_slice(&jpeg[2..]);
        patched = v;
        &patched
    };
    let mut dec = jpeg_decoder::Decoder::new(data);
    let pixels = dec.decode().map_err(|e| format!("JPEG: {e}"))?;
    let info = dec.info().ok_or("JPEG: no header")?;
    if u32::from(info.width) != width || u32::from(info.height) != height {
        return Err(format!("JPEG is {}x{}, the stream is {width}x{height}", info.width, info.height));
    }
    if info.pixel_format != jpeg_decoder::PixelFormat::RGB24 || pixels.len() != rgb.len() {
        return Err(format!("JPEG pixel format {:?}, expected 3-component colour", info.pixel_format));
    }
    rgb.copy_from_slice(&pixels);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_jpeg(w: u16, h: u16) -> (Vec<u8>, Vec<u8>) {
        let mut rgb = Vec::with_capacity(usize::from(w) * usize::from(h) * 3);
        for y in 0..h {
            for x in 0..w {
                rgb.extend_from_slice(&[(x * 4) as u8, (y * 4) as u8, ((x + y) * 2) as u8]);
            }
        }
        let mut out = Vec::new();
        jpeg_encoder::Encoder::new(&mut out, 90).encode(&rgb, w, h, jpeg_encoder::ColorType::Rgb).unwrap();
        (out, rgb)
    }

    /// The JPEG with every DHT segment removed, as a table-less MJPEG camera sends it.
    fn strip_dht(jpeg: &[u8]) -> Vec<u8> {
        let mut out = jpeg[..2].to_vec();
        let mut i = 2;
        loop {
            let marker = jpeg[i + 1];
            if marker == 0xDA {
                out.extend_from_slice(&jpeg[i..]);
                return out;
            }
            let len = usize::from(u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]));
            if marker != 0xC4 {
                out.extend_from_slice(&jpeg[i..i + 2 + len]);
            }
            i += 2 + len;
        }
    }

    #[test]
    fn decodes_a_jpeg_with_tables() {
        let (jpeg, src) = test_jpeg(32, 16);
        assert!(has_huffman_tables(&jpeg).unwrap());
        let mut rgb = vec![0; 32 * 16 * 3];
        decode_into(&jpeg, 32, 16, &mut rgb).unwrap();
        let max_err = rgb.iter().zip(&src).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
        assert!(max_err < 40, "max error {max_err}");
    }

    #[test]
    fn table_less_mjpeg_decodes_with_annex_k_tables() {
        let (jpeg, _) = test_jpeg(32, 16);
        let bare = strip_dht(&jpeg);
        assert!(!has_huffman_tables(&bare).unwrap());
        assert!(jpeg_decoder::Decoder::new(&bare[..]).decode().is_err(), "plain decoder needs the tables");
        let (mut a, mut b) = (vec![0; 32 * 16 * 3], vec![0; 32 * 16 * 3]);
        decode_into(&jpeg, 32, 16, &mut a).unwrap();
        decode_into(&bare, 32, 16, &mut b).unwrap();
        assert_eq!(a, b, "the encoder used the Annex K tables, so the images are identical");
    }

    #[test]
    fn bad_frames_get_clear_errors() {
        let (jpeg, _) = test_jpeg(32, 16);
        let mut rgb = vec![0; 32 * 16 * 3];
        assert!(decode_into(&[1, 2, 3, 4], 32, 16, &mut rgb).unwrap_err().contains("no SOI"));
        assert!(decode_into(&jpeg[..40], 32, 16, &mut rgb).is_err());
        assert!(decode_into(&jpeg, 64, 16, &mut rgb).unwrap_err().contains("32x16"));
    }
}
