//! Video files: a camera's video as one file, `video/<cam>.mp4` (or `.mov`, `.mkv`), instead of
//! a folder of numbered frames. Frame n is the n-th frame the decoder gives out (display order,
//! from 0), so the frame numbers mean what a frame folder's file names mean.
//!
//! The files are read by the `ffprobe` and `ffmpeg` programs (Debian's `ffmpeg` package), each
//! run as a child process whose output is read over a pipe: [`probe`] lists the first video
//! stream's packets (no decoding) for the frame count, the size and the frame rate, and refuses
//! a variable frame rate or a stream shorter than its file declares; [`decode_frames`] decodes a
//! range of frames as 8-bit RGB (`-f rawvideo -pix_fmt rgb24`), seeking to the range first.
//!
//! Why `std::process` rather than a crate: the crates that wrap the programs (e.g.
//! `ffmpeg-sidecar`) add a downloader, which must stay off, and a parser of ffmpeg's progress
//! lines, which is not needed here; what is left is building three fixed command lines and
//! reading a pipe, which `std::process::Command` does. Linking the libraries instead
//! (`ffmpeg-next`) would tie the build to the installed libav* versions and their headers.

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{Context, Result, anyhow, bail};
use image::{DynamicImage, RgbImage};

use crate::folder::FrameFile;
use crate::issue::Issue;
use crate::types::CaptureYaml;

/// The file name extensions of a camera's video file, lower case.
pub const EXTS: &[&str] = &["mp4", "mov", "mkv"];

/// What to tell a user who has no ffmpeg.
pub const INSTALL: &str =
    "install ffmpeg (Debian/Ubuntu: `apt-get install ffmpeg`), which provides ffmpeg and ffprobe";

/// Whether a capture-relative path is a camera's video file (`video/<cam>.mp4|mov|mkv`).
pub fn is_video_file(rel: &str) -> bool {
    rel.rsplit_once('.')
        .is_some_and(|(_, ext)| EXTS.contains(&ext.to_ascii_lowercase().as_str()))
}

/// The first video stream of a file, as [`probe`] found it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VideoStream {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Frames in the stream (its packets; one frame each).
    pub frames: u32,
    /// Frames per second, from the spacing of the frames' timestamps.
    pub fps: f64,
}

/// A command for one of the ffmpeg programs, quiet except for errors (and for `ffmpeg`, never
/// reading the terminal).
pub fn tool(program: &str) -> Command {
    let mut c = Command::new(program);
    c.args(["-hide_banner", "-v", "error"]);
    if program == "ffmpeg" {
        c.arg("-nostdin");
    }
    c
}

/// Runs a prepared command to its end, capturing stdout and stderr; a program that is not
/// installed is named with what to install.
fn output_of(cmd: &mut Command) -> Result<std::process::Output> {
    let program = cmd.get_program().to_string_lossy().into_owned();
    cmd.stdin(Stdio::null())
        .output()
        .map_err(|e| missing_program(&program, e))
}

/// The error for a program that could not be started.
pub fn missing_program(program: &str, e: std::io::Error) -> anyhow::Error {
    if e.kind() == std::io::ErrorKind::NotFound {
        anyhow!("the `{program}` program is not installed: {INSTALL}")
    } else {
        anyhow!("cannot run `{program}`: {e}")
    }
}

/// The first line of a program's stderr, trimmed (what ffmpeg says went wrong).
fn first_line(stderr: &[u8]) -> String {
    String::from_utf8_lossy(stderr)
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("no message")
        .to_string()
}

/// ffprobe's answer: the stream facts and the packets' timestamps.
#[derive(serde::Deserialize)]
struct Probe {
    #[serde(default)]
    streams: Vec<ProbeStream>,
    #[serde(default)]
    packets: Vec<ProbePacket>,
}

#[derive(serde::Deserialize)]
struct ProbeStream {
    width: Option<u32>,
    height: Option<u32>,
    time_base: Option<String>,
    nb_frames: Option<String>,
}

#[derive(serde::Deserialize)]
struct ProbePacket {
    pts: Option<i64>,
}

/// Reads the first video stream's facts without decoding it. Errors name the file and say
/// what is wrong: not a video ffprobe can read, no video stream, fewer frames than the file
/// declares (cut short), or a variable frame rate (naming the first irregular frame).
pub fn probe(path: &Path) -> Result<VideoStream> {
    let name = path.display();
    let out = probe_output(path)?;
    let p: Probe = serde_json::from_slice(&out.stdout)
        .with_context(|| format!("{name}: ffprobe's answer is not the JSON expected"))?;
    let s = p.streams.first().ok_or_else(|| {
        anyhow!("{name}: the file has no video stream (audio only?): give the camera's video")
    })?;
    let (Some(width), Some(height)) = (s.width, s.height) else {
        bail!("{name}: the video stream has no frame size");
    };
    let frames = p.packets.len() as u32;
    if frames == 0 {
        bail!("{name}: the video stream has no frames");
    }
    if let Some(declared) = s.nb_frames.as_deref().and_then(|n| n.parse::<u32>().ok())
        && declared > frames
    {
        bail!(
            "{name}: short stream: the file declares {declared} frames but the stream ends after frame {} ({frames} frames; {}): the file is cut short, copy it again",
            frames - 1,
            first_line(&out.stderr)
        );
    }
    if !out.stderr.is_empty() {
        bail!("{name}: damaged video: {}", first_line(&out.stderr));
    }
    let tb = time_base(s.time_base.as_deref()).with_context(|| name.to_string())?;
    let pts: Vec<i64> = p.packets.iter().filter_map(|p| p.pts).collect();
    let fps = constant_rate(&pts, tb).map_err(|e| anyhow!("{name}: {e}"))?;
    Ok(VideoStream {
        width,
        height,
        frames,
        fps,
    })
}

/// Runs ffprobe on `path` for [`probe`]; a file ffprobe cannot read is "not a video".
fn probe_output(path: &Path) -> Result<std::process::Output> {
    let out = output_of(
        tool("ffprobe")
            .args([
                "-select_streams",
                "v:0",
                "-show_entries",
                "stream=width,height,time_base,nb_frames:packet=pts",
                "-of",
                "json",
            ])
            .arg(path),
    )?;
    if !out.status.success() {
        bail!(
            "{}: not a video ffprobe can read ({}): give an MP4, MOV or MKV file, or a folder of frames",
            path.display(),
            first_line(&out.stderr)
        );
    }
    Ok(out)
}

/// `num/den` seconds per timestamp tick.
fn time_base(text: Option<&str>) -> Result<f64> {
    let t = text.ok_or_else(|| anyhow!("the video stream has no time base"))?;
    let (n, d) = t
        .split_once('/')
        .ok_or_else(|| anyhow!("time base `{t}` is not num/den"))?;
    let (n, d): (f64, f64) = (n.parse()?, d.parse()?);
    if !(n > 0.0 && d > 0.0) {
        bail!("time base `{t}` is not positive");
    }
    Ok(n / d)
}

/// The frame rate of frames with timestamps `pts` (ticks of `tb` seconds, in any order): the
/// median spacing of the sorted timestamps gives the rate, and a frame whose spacing from the
/// one before differs from the median by more than a quarter of it means a variable frame
/// rate, an error naming that frame. A single frame, or no timestamps, has no spacing to
/// check; its rate is 0 (unknown).
pub fn constant_rate(pts: &[i64], tb: f64) -> Result<f64> {
    let mut t = pts.to_vec();
    t.sort_unstable();
    let gaps: Vec<i64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if gaps.is_empty() {
        return Ok(0.0);
    }
    let mut sorted = gaps.clone();
    sorted.sort_unstable();
    let median = sorted[sorted.len() / 2] as f64;
    if median <= 0.0 {
        bail!("frames share timestamps: the stream's timing is broken; re-encode the file");
    }
    if let Some(i) = gaps
        .iter()
        .position(|&g| (g as f64 - median).abs() > 0.25 * median)
    {
        bail!(
            "variable frame rate: frame {} comes {:.4} s after frame {} where frames are {:.4} s apart: \
             re-encode at a constant rate, e.g. `ffmpeg -i IN -fps_mode cfr -r FPS OUT.mp4`",
            i + 1,
            gaps[i] as f64 * tb,
            i,
            median * tb
        );
    }
    Ok(1.0 / (median * tb))
}

/// Decodes frames `first .. first + count` of `path` (frame numbers of [`probe`]'s count) as
/// RGB images, calling `each(frame, image)` in frame order. It seeks to half a frame before
/// `first` (ffmpeg decodes from the key frame before and drops the frames in front), so a
/// range costs its own frames and at most one group of pictures more. Errors name the file and
/// the frame: a stream that ends early or a frame the decoder reports damaged.
pub fn decode_frames(
    path: &Path,
    stream: &VideoStream,
    first: u32,
    count: u32,
    mut each: impl FnMut(u32, DynamicImage) -> Result<()>,
) -> Result<()> {
    let mut cmd = tool("ffmpeg");
    if first > 0 && stream.fps > 0.0 {
        cmd.args(["-ss", &format!("{:.6}", (first as f64 - 0.5) / stream.fps)]);
    }
    cmd.args(["-threads", "1", "-i"]).arg(path).args([
        "-map",
        "0:v:0",
        "-frames:v",
        &count.to_string(),
        "-fps_mode",
        "passthrough",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-",
    ]);
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| missing_program("ffmpeg", e))?;
    let stderr = child.stderr.take().expect("piped");
    let errors = std::thread::spawn(move || read_all(stderr));
    let mut stdout = child.stdout.take().expect("piped");
    let got = read_frames(&mut stdout, stream, first, count, &mut each);
    drop(stdout);
    let status = child.wait()?;
    let errors = errors.join().unwrap_or_default();
    let n = got?;
    check_decode(path, first, count, n, status.success(), &errors)
}

/// Frame `frame` of a video file as 8-bit grey (Rec. 709 luma, as [`crate::load_gray8`] turns
/// a frame file grey): probes the file, then decodes from the key frame before `frame`.
/// Errors name the file and the frame.
pub fn frame_gray8(path: &Path, frame: u32) -> Result<image::GrayImage> {
    let s = probe(path)?;
    if frame >= s.frames {
        bail!(
            "{}: no frame {frame}: the video has {} frames (0..{})",
            path.display(),
            s.frames,
            s.frames - 1
        );
    }
    let mut got = None;
    decode_frames(path, &s, frame, 1, |_, img| {
        got = Some(img.into_luma8());
        Ok(())
    })?;
    got.ok_or_else(|| anyhow!("{}: frame {frame} was not decoded", path.display()))
}

/// Frame `frame` of a camera's video as 8-bit grey, whichever form it has: a video file
/// (`video/<cam>.mp4`, decoded by [`frame_gray8`]) or a frame file (`video/<cam>/NNNNNN.jpg`,
/// which is that frame alone).
pub fn load_frame_gray8(path: &Path, frame: u32) -> Result<image::GrayImage> {
    if is_video_file(&path.to_string_lossy()) {
        frame_gray8(path, frame)
    } else {
        crate::load_gray8(path)
    }
}

/// Everything a reader gives, lossily as text.
fn read_all(mut r: impl Read) -> Vec<u8> {
    let mut v = Vec::new();
    let _ = r.read_to_end(&mut v);
    v
}

/// Reads up to `count` raw RGB frames from ffmpeg's stdout into `each`; returns how many came.
fn read_frames(
    out: &mut impl Read,
    s: &VideoStream,
    first: u32,
    count: u32,
    each: &mut impl FnMut(u32, DynamicImage) -> Result<()>,
) -> Result<u32> {
    let size = s.width as usize * s.height as usize * 3;
    for n in 0..count {
        let mut buf = vec![0u8; size];
        if read_full(out, &mut buf)? < size {
            return Ok(n);
        }
        let img = RgbImage::from_raw(s.width, s.height, buf).expect("sized buffer");
        each(first + n, DynamicImage::ImageRgb8(img))?;
    }
    Ok(count)
}

/// Fills `buf` from `r` as far as it goes; returns the bytes read (less at the end).
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> Result<usize> {
    let mut done = 0;
    while done < buf.len() {
        match r.read(&mut buf[done..])? {
            0 => break,
            k => done += k,
        }
    }
    Ok(done)
}

/// The verdict on one decode: every frame asked for came, and ffmpeg reported nothing.
fn check_decode(
    path: &Path,
    first: u32,
    count: u32,
    got: u32,
    success: bool,
    errors: &[u8],
) -> Result<()> {
    let name = path.display();
    if !errors.is_empty() || !success {
        bail!(
            "{name}: frame {} could not be decoded ({}): the file is damaged; copy or export it again",
            first + got,
            first_line(errors)
        );
    }
    if got < count {
        bail!(
            "{name}: short stream: the video ends at frame {} but frames {first}..{} were expected: the file is cut short; copy it again",
            (first + got).saturating_sub(1),
            first + count - 1
        );
    }
    Ok(())
}

/// `video/<cam>.mp4|mov|mkv` of one camera: probes it and returns its frames (every frame
/// names the file), or `None` with the error added. The frame size must be `image_size`, and
/// a frame rate other than `fps` (by more than 0.5 %) is a warning.
pub(crate) fn scan_camera_file(
    root: &Path,
    rel: &str,
    config: Option<&CaptureYaml>,
    issues: &mut Vec<Issue>,
) -> Option<Vec<FrameFile>> {
    let s = match probe(&root.join(rel)) {
        Ok(s) => s,
        Err(e) => {
            let text = format!("{e:#}");
            let text = text.strip_prefix(&format!("{}: ", root.join(rel).display()));
            issues.push(Issue::error(rel, text.unwrap_or(&format!("{e:#}"))));
            return None;
        }
    };
    if let Some(c) = config {
        check_stream(rel, &s, c, issues);
    }
    Some(
        (0..s.frames)
            .map(|frame| FrameFile {
                frame,
                path: rel.to_string(),
            })
            .collect(),
    )
}

/// A video file's size and rate against `capture.yaml`.
fn check_stream(rel: &str, s: &VideoStream, c: &CaptureYaml, issues: &mut Vec<Issue>) {
    let [w, h] = c.image_size;
    if (s.width, s.height) != (w, h) {
        issues.push(Issue::error(
            rel,
            format!(
                "video frames are {}x{} but capture.yaml image_size is {w}x{h}: re-export at the capture size or correct image_size",
                s.width, s.height
            ),
        ));
    }
    if s.fps > 0.0 && c.fps > 0.0 && (s.fps / c.fps - 1.0).abs() > 0.005 {
        issues.push(Issue::warning(
            rel,
            format!(
                "the video runs at {:.3} frames per second but capture.yaml says fps: {}: correct one of them",
                s.fps, c.fps
            ),
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_spacing_gives_the_rate_and_a_jump_names_the_frame() {
        // B-frame order, 24 fps in a 1/12288 time base.
        let pts = [0, 1024, 512, 1536, 2048, 2560];
        let fps = constant_rate(&pts, 1.0 / 12288.0).unwrap();
        assert!((fps - 24.0).abs() < 1e-9, "{fps}");
        // Millisecond time base: 41 and 42 ms gaps are one rate.
        assert!((constant_rate(&[0, 42, 83, 125, 167], 1e-3).unwrap() - 24.0).abs() < 0.3);
        let err = constant_rate(&[0, 512, 1024, 3072, 3584], 1.0 / 12288.0).unwrap_err();
        assert!(err.to_string().contains("frame 3 comes"), "{err}");
        assert_eq!(constant_rate(&[7], 1.0).unwrap(), 0.0);
    }

    #[test]
    fn video_files_are_known_by_extension() {
        assert!(is_video_file("video/cam0.mp4") && is_video_file("video/cam0.MKV"));
        assert!(is_video_file("video/c.mov") && !is_video_file("video/cam0/000001.jpg"));
    }

    #[test]
    fn a_missing_program_is_named_with_what_to_install() {
        let e = output_of(&mut tool("ffprobe-that-is-not-installed")).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("ffprobe-that-is-not-installed")
                && text.contains("apt-get install ffmpeg"),
            "{text}"
        );
    }

    #[test]
    fn time_base_is_num_over_den() {
        assert!((time_base(Some("1/12288")).unwrap() - 1.0 / 12288.0).abs() < 1e-15);
        assert!(time_base(Some("0/1")).is_err() && time_base(None).is_err());
    }
}
