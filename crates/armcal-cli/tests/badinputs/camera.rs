//! Bad inputs of the webcam commands: recorded streams with bad `stream.toml` fields or damaged
//! frames, absurd frame counts, missing devices and folders, an output folder already in use.

use super::Case;
use super::files::{TOML_BAD, args, field_cases};

/// A valid YUYV stream description (its frames are added per case where needed).
const STREAM: &str =
    "format = \"yuyv\"\nwidth_px = 160\nheight_px = 120\nbytes_per_line = 336\nfps = 30.0\n";

pub(super) fn camera_cases(out: &mut Vec<Case>) {
    let grab = args(&[&[
        "camera",
        "grab",
        "--replay",
        "{C}/st",
        "--out",
        "{C}/o/grab.png",
    ]]);
    let record = args(&[&[
        "camera",
        "record",
        "--replay",
        "{C}/st",
        "--frames",
        "2",
        "--out",
        "{C}/o/rec",
    ]]);
    let pick = |i: usize| {
        if i.is_multiple_of(2) {
            grab.clone()
        } else {
            record.clone()
        }
    };
    field_cases(
        out,
        "stream",
        "st/stream.toml",
        STREAM,
        '=',
        TOML_BAD,
        &[],
        &pick,
    );
    for (i, (key, v)) in [
        ("width_px", "0"),
        ("width_px", "161"),
        ("width_px", "99999"),
        ("height_px", "0"),
        ("bytes_per_line", "100"),
        ("bytes_per_line", "4000000000"),
        ("fps", "0.0"),
        ("fps", "-30.0"),
        ("format", "\"rgb24\""),
    ]
    .into_iter()
    .enumerate()
    {
        let text = STREAM
            .lines()
            .map(|l| {
                if l.starts_with(&format!("{key} =")) {
                    format!("{key} = {v}")
                } else {
                    l.to_owned()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        out.push(
            Case::fail(format!("stream-{key}-{v}"), &pick(i), &["stream.toml", key])
                .file("st/stream.toml", text),
        );
    }
    out.push(
        Case::fail("stream-unknown-field", &grab, &["stream.toml", "colour"])
            .file("st/stream.toml", format!("{STREAM}colour = 1\n")),
    );
    // Frames that are not what the stream says: short, empty, foreign bytes, a truncated JPEG.
    let mjpeg = "format = \"mjpeg\"\nwidth_px = 160\nheight_px = 120\n";
    let damaged: [(&str, &str, Vec<u8>, &str); 5] = [
        ("yuyv-short", STREAM, vec![16; 1000], "truncated"),
        ("yuyv-empty", STREAM, Vec::new(), "truncated"),
        ("mjpeg-text", mjpeg, b"not a frame".to_vec(), "not a JPEG"),
        (
            "mjpeg-truncated",
            mjpeg,
            vec![0xFF, 0xD8, 0xFF, 0xE0, 0, 16, 1, 2],
            "truncated",
        ),
        ("mjpeg-no-scan", mjpeg, vec![0xFF, 0xD8, 0xFF, 0xD9], "JPEG"),
    ];
    for (i, (what, meta, frame, m)) in damaged.into_iter().enumerate() {
        out.push(
            Case::fail(
                format!("stream-frame-{what}"),
                &pick(i),
                &["frame000000.raw", m],
            )
            .file("st/stream.toml", meta)
            .file("st/frame000000.raw", frame),
        );
    }
    out.push(
        Case::fail("stream-no-frames", &grab, &["st", "no raw frames"])
            .file("st/stream.toml", STREAM),
    );
    out.push(Case::fail(
        "stream-missing-folder",
        &grab,
        &["st", "stream.toml"],
    ));
    let yuyv_frame = vec![128u8; 336 * 120];
    for (what, extra, m) in [
        ("frames-0", &["--frames", "0"][..], "--frames"),
        ("frames-huge", &["--frames", "100000000"][..], "--frames"),
        ("frames-negative", &["--frames=-3"][..], "--frames"),
        ("skip-huge", &["--skip", "99999999"][..], "--skip"),
    ] {
        let a: Vec<&str> = [
            "camera",
            "record",
            "--replay",
            "{C}/st",
            "--out",
            "{C}/o/rec",
        ]
        .into_iter()
        .chain(extra.iter().copied())
        .collect();
        out.push(
            Case::fail(format!("record-{what}"), &a, &[m])
                .file("st/stream.toml", STREAM)
                .file("st/frame000000.raw", yuyv_frame.clone()),
        );
    }
    // Recording into a folder that holds files (the sentinels of `o/`) is refused.
    out.push(
        Case::fail(
            "record-into-used-folder",
            &["camera", "record", "--replay", "{C}/st", "--out", "{C}/o"],
            &["--out", "not empty"],
        )
        .file("st/stream.toml", STREAM)
        .file("st/frame000000.raw", yuyv_frame),
    );
    out.push(Case::fail(
        "grab-missing-device",
        &[
            "camera",
            "grab",
            "--device",
            "{C}/video9",
            "--out",
            "{C}/o/grab.png",
        ],
        &["video9", "no such device"],
    ));
    out.push(
        Case::fail(
            "grab-not-a-device",
            &[
                "camera",
                "grab",
                "--device",
                "{C}/video3",
                "--out",
                "{C}/o/grab.png",
            ],
            &["video3", "not a V4L2 device"],
        )
        .file("video3", "just a file"),
    );
}
