//! Recorded webcam streams (as the device delivered them) decoded by armcal and compared with
//! OpenCV's decoding of the same bytes (`tools/webcam/make_fixtures.py` made both; the thresholds
//! are in `fixtures/webcam/reference.json`). No device is needed.

use std::path::{Path, PathBuf};

use armcal_drivers::rig::RigFile;
use armcal_drivers::webcam::{PixelFormat, RecordedStream, Webcam, jpeg};
use armcal_hw::Camera;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/webcam")
}

fn reference() -> serde_json::Value {
    let text = std::fs::read_to_string(fixtures().join("reference.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Mean and largest absolute difference per channel value between two RGB8 images.
fn difference(a: &[u8], b: &[u8]) -> (f64, u8) {
    assert_eq!(a.len(), b.len());
    let mut sum = 0u64;
    let mut max = 0u8;
    for (x, y) in a.iter().zip(b) {
        let d = x.abs_diff(*y);
        sum += u64::from(d);
        max = max.max(d);
    }
    (sum as f64 / a.len() as f64, max)
}

/// Every frame of a stream, decoded through the `Camera` trait, against OpenCV's expected PNGs.
fn compare(name: &str) -> Vec<(f64, u8)> {
    let dir = fixtures().join(name);
    let mut cam = Webcam::replay(&dir).unwrap();
    let n = cam.source_mut().files().len();
    assert_eq!(n, 2, "{name}: frames in the fixture");
    let mut out = Vec::new();
    for i in 0..n {
        let frame = cam.grab().unwrap();
        let expected = image::open(dir.join(format!("expected/frame{i:06}.png")))
            .unwrap()
            .into_rgb8();
        assert_eq!((frame.width(), frame.height()), expected.dimensions());
        // How the colour was stored goes with the frame to the vision stage: an MJPEG frame
        // carries its (completed) file and the subsampling of its header, YUYV is 4:2:2.
        match cam.format().format {
            PixelFormat::Mjpeg => {
                let file = frame.jpeg().expect("an MJPEG frame carries its file");
                let again = armcal_vision::decode::decode_jpeg(file).unwrap();
                assert_eq!(
                    again.as_raw().as_slice(),
                    frame.rgb(),
                    "{name}: file ≠ frame"
                );
                let header = armcal_vision::decode::chroma_sampling(file).factors();
                assert_eq!(frame.chroma_subsampling(), header, "{name}");
            }
            PixelFormat::Yuyv => {
                assert_eq!(frame.jpeg(), None);
                assert_eq!(frame.chroma_subsampling(), (2, 1), "{name}");
            }
        }
        let d = difference(frame.rgb(), expected.as_raw());
        eprintln!(
            "{name} frame {i}: armcal vs OpenCV mean {:.4}, max {} grey levels",
            d.0, d.1
        );
        out.push(d);
    }
    out
}

#[test]
fn mjpeg_frames_decode_as_opencv_decodes_them_with_and_without_huffman_tables() {
    let limit = reference()["thresholds"]["mjpeg_mean_abs_max"]
        .as_f64()
        .unwrap();
    for name in ["mjpeg", "mjpeg_no_dht"] {
        for (mean, max) in compare(name) {
            assert!(mean < limit, "{name}: mean {mean} ≥ {limit}");
            // Chroma upsampling and IDCT rounding differ between decoders at colour edges, by a
            // few levels (3 measured).
            assert!(max <= 8, "{name}: max {max}");
        }
    }
    // The stripped frames really lack the tables (the walk inserts them), the others have them.
    let stream = RecordedStream::open(&fixtures().join("mjpeg_no_dht")).unwrap();
    for f in stream.files() {
        let bytes = std::fs::read(f).unwrap();
        assert!(matches!(
            jpeg::with_huffman_tables(&bytes),
            std::borrow::Cow::Owned(_)
        ));
    }
    let stream = RecordedStream::open(&fixtures().join("mjpeg")).unwrap();
    let bytes = std::fs::read(&stream.files()[0]).unwrap();
    assert!(matches!(
        jpeg::with_huffman_tables(&bytes),
        std::borrow::Cow::Borrowed(_)
    ));
}

#[test]
fn yuyv_frames_decode_within_one_grey_level_of_opencv_padded_rows_or_not() {
    let limit = reference()["thresholds"]["yuyv_max_abs_max"]
        .as_u64()
        .unwrap();
    for name in ["yuyv", "yuyv_padded"] {
        for (_, max) in compare(name) {
            assert!(u64::from(max) <= limit, "{name}: max {max} > {limit}");
        }
    }
}

#[test]
fn a_recorded_stream_replays_round_and_round_with_timestamps_from_its_rate() {
    let mut cam = Webcam::replay(&fixtures().join("yuyv_padded")).unwrap();
    let f = cam.format();
    assert_eq!(f.format, PixelFormat::Yuyv);
    assert_eq!(f.bytes_per_line, Some(336));
    let frames: Vec<_> = (0..3).map(|_| cam.grab().unwrap()).collect();
    assert_eq!(frames[0].rgb(), frames[2].rgb());
    assert_ne!(frames[0].rgb(), frames[1].rgb());
    let t: Vec<f64> = frames.iter().map(|f| f.timestamp_secs()).collect();
    assert!((t[1] - 1.0 / 30.0).abs() < 1e-12 && (t[2] - 2.0 / 30.0).abs() < 1e-12);
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("armcal-webcam-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_damaged_frame_is_an_error_naming_its_file() {
    let dir = temp_dir("damaged");
    let src = fixtures().join("mjpeg");
    std::fs::copy(src.join("stream.toml"), dir.join("stream.toml")).unwrap();
    let bytes = std::fs::read(src.join("frame000000.raw")).unwrap();
    std::fs::write(dir.join("frame000000.raw"), &bytes[..bytes.len() / 2]).unwrap();
    let mut cam = Webcam::replay(&dir).unwrap();
    let e = cam.grab().unwrap_err().to_string();
    assert!(
        e.contains("frame000000.raw") && e.contains("truncated"),
        "{e}"
    );
    // A YUYV stream whose frame is short by a row.
    let src = fixtures().join("yuyv");
    std::fs::copy(src.join("stream.toml"), dir.join("stream.toml")).unwrap();
    let bytes = std::fs::read(src.join("frame000000.raw")).unwrap();
    std::fs::write(dir.join("frame000000.raw"), &bytes[..bytes.len() - 320]).unwrap();
    let e = Webcam::replay(&dir)
        .unwrap()
        .grab()
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame000000.raw") && e.contains("YUYV"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_rig_file_opens_a_recorded_stream_as_its_camera() {
    let dir = temp_dir("rig");
    let stream = fixtures().join("mjpeg_no_dht");
    let rig = format!(
        "[bus]\nprotocol = \"feetech\"\nport = \"/dev/ttyUSB0\"\n\n[camera]\nstream_dir = \"{}\"\n\n[vision]\nintrinsics = \"c.yaml\"\nboard = \"b.toml\"\npattern = \"p.toml\"\n\n[[joints]]\nid = 1\nmap = {{ zero_ticks = 2048.0, direction = \"forward\", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }}\n",
        stream.display()
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, &rig).unwrap();
    let mut cam = RigFile::load(&path).unwrap().open_camera().unwrap();
    let f = cam.grab().unwrap();
    assert_eq!((f.width(), f.height()), (160, 120));
    // Two camera sources at once are refused, and a webcam that is not there names its node.
    std::fs::write(&path, rig.replace("[camera]\n", "[camera]\nindex = 0\n")).unwrap();
    let e = RigFile::load(&path).unwrap_err().to_string();
    assert!(e.contains("only one of"), "{e}");
    let fake = dir.join("video7");
    std::fs::write(&fake, b"").unwrap();
    let text = rig.replace(
        &format!("stream_dir = \"{}\"", stream.display()),
        &format!("device = \"{}\"", fake.display()),
    );
    std::fs::write(&path, text).unwrap();
    let e = RigFile::load(&path)
        .unwrap()
        .open_camera()
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("video7") && e.contains("not a V4L2 device"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
