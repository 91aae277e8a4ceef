//! Video files read through ffmpeg: a chunk decodes to the same frames as the whole stream in
//! every container, and each bad file (variable frame rate, no video stream, cut short, not a
//! video) is refused with an error naming the file and the frame. These tests need the
//! `ffmpeg` program (Debian package `ffmpeg`, which `scripts/test` installs); without it they
//! fail saying so.

use std::path::{Path, PathBuf};
use std::process::Command;

use jawkit_capture::video_file::{INSTALL, decode_frames, probe};

/// Runs ffmpeg with `args` (a test source into `out`); fails naming ffmpeg if it is missing.
fn ffmpeg(args: &[&str], out: &Path) {
    let o = Command::new("ffmpeg")
        .args(["-hide_banner", "-v", "error", "-y"])
        .args(args)
        .arg(out)
        .output()
        .unwrap_or_else(|e| panic!("these tests need the ffmpeg program ({e}): {INSTALL}"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A 40-frame 24 fps test pattern of 64x48 in `name` (its extension picks the container).
fn pattern(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    let src = "testsrc=size=64x48:rate=24";
    ffmpeg(
        &[
            "-f",
            "lavfi",
            "-i",
            src,
            "-frames:v",
            "40",
            "-pix_fmt",
            "yuv420p",
        ],
        &p,
    );
    p
}

/// The RGB bytes of frames `first .. first + n`.
fn decoded(p: &Path, first: u32, n: u32) -> Vec<Vec<u8>> {
    let s = probe(p).unwrap();
    let mut out = Vec::new();
    decode_frames(p, &s, first, n, |k, img| {
        assert_eq!(k, first + out.len() as u32);
        out.push(img.into_rgb8().into_raw());
        Ok(())
    })
    .unwrap();
    out
}

#[test]
fn a_chunk_decodes_to_the_frames_of_the_whole_stream_in_every_container() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["a.mp4", "a.mov", "a.mkv"] {
        let p = pattern(dir.path(), name);
        let s = probe(&p).unwrap();
        assert_eq!((s.width, s.height, s.frames), (64, 48, 40), "{name}");
        assert!((s.fps - 24.0).abs() < 0.3, "{name}: {}", s.fps);
        let all = decoded(&p, 0, 40);
        for (first, n) in [(0, 16), (16, 16), (29, 11), (39, 1)] {
            let part = decoded(&p, first, n);
            assert!(
                part == all[first as usize..(first + n) as usize],
                "{name}: frames {first}.. differ from the whole decode"
            );
        }
        // The test pattern moves: neighbouring frames differ, so a one-frame slip would show.
        assert_ne!(all[16], all[17]);
    }
}

#[test]
fn variable_frame_rate_is_refused_naming_the_file_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("vfr.mkv");
    let args = [
        "-f",
        "lavfi",
        "-i",
        "testsrc=size=64x48:rate=24",
        "-frames:v",
        "20",
        "-vf",
        "setpts='if(lt(N,8),N,N+5)/24/TB'",
        "-fps_mode",
        "passthrough",
    ];
    ffmpeg(&args, &p);
    let e = format!("{:#}", probe(&p).unwrap_err());
    assert!(
        e.contains("vfr.mkv") && e.contains("variable frame rate") && e.contains("frame 8 comes"),
        "{e}"
    );
}

#[test]
fn a_file_without_a_video_stream_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cam0.mp4");
    ffmpeg(&["-f", "lavfi", "-i", "sine=d=1"], &p);
    let e = format!("{:#}", probe(&p).unwrap_err());
    assert!(
        e.contains("cam0.mp4") && e.contains("no video stream"),
        "{e}"
    );
}

#[test]
fn a_file_cut_short_is_refused_naming_the_last_frame() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("whole.mp4");
    let src = "testsrc=size=64x48:rate=24";
    let args = [
        "-f",
        "lavfi",
        "-i",
        src,
        "-frames:v",
        "100",
        "-movflags",
        "+faststart",
    ];
    ffmpeg(&args, &p);
    let bytes = std::fs::read(&p).unwrap();
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = format!("{:#}", probe(&cut).unwrap_err());
    assert!(
        e.contains("cut.mp4") && e.contains("short stream") && e.contains("declares 100 frames"),
        "{e}"
    );
}

#[test]
fn decoding_past_the_end_names_the_file_and_the_last_frame() {
    let dir = tempfile::tempdir().unwrap();
    let p = pattern(dir.path(), "cam2.mkv");
    let mut s = probe(&p).unwrap();
    s.frames = 50; // as if the stream had promised more than it holds
    let e = decode_frames(&p, &s, 30, 20, |_, _| Ok(())).unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("cam2.mkv") && e.contains("ends at frame 39") && e.contains("30..49"),
        "{e}"
    );
}

#[test]
fn a_file_that_is_not_a_video_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cam1.mov");
    std::fs::write(&p, b"these are not the frames you are looking for").unwrap();
    let e = format!("{:#}", probe(&p).unwrap_err());
    assert!(e.contains("cam1.mov") && e.contains("not a video"), "{e}");
}

#[test]
fn one_frame_is_decoded_grey_as_a_frame_file_would_be_and_a_frame_past_the_end_is_named() {
    use jawkit_capture::video_file::{frame_gray8, load_frame_gray8};
    let dir = tempfile::tempdir().unwrap();
    let p = pattern(dir.path(), "a.mp4");
    let all = decoded(&p, 0, 40);
    for k in [0, 17, 39] {
        let grey = load_frame_gray8(&p, k).unwrap();
        assert_eq!(grey.dimensions(), (64, 48));
        let want = image::RgbImage::from_raw(64, 48, all[k as usize].clone()).unwrap();
        let want = image::DynamicImage::ImageRgb8(want).into_luma8();
        assert_eq!(
            grey, want,
            "frame {k}: the frame the whole stream gives there, in grey"
        );
    }
    let e = format!("{:#}", frame_gray8(&p, 40).unwrap_err());
    assert!(
        e.contains("a.mp4") && e.contains("no frame 40") && e.contains("40 frames"),
        "{e}"
    );
    // A frame file is that frame alone, whatever the number.
    let jpg = dir.path().join("000003.png");
    image::GrayImage::from_pixel(8, 4, image::Luma([9]))
        .save(&jpg)
        .unwrap();
    assert_eq!(load_frame_gray8(&jpg, 3).unwrap().get_pixel(7, 3).0, [9]);
}
