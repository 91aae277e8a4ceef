//! MP4 videos for a simulated capture (`jawkit simulate --video mp4`): each camera's frame
//! folder `video/<cam>/` becomes one file `video/<cam>.mp4`, as an action camera writes it.
//!
//! The frames are the folder's JPEGs, encoded by the `ffmpeg` program (a child process) with
//! libx264 at a fixed quality (`-crf 18`, 4:2:0, one key frame a second) on one thread, with
//! ffmpeg's bit-exact flags and no metadata, so the same frames give a byte-identical file
//! (`tests::encoding_is_deterministic`). The file is written under a hidden name and renamed
//! into place; then the frame folder is removed.

use std::path::Path;

use anyhow::{Context, Result, bail};
use jawkit_capture::video_file::{missing_program, tool};

/// The x264 constant rate factor: visually lossless, as good action cameras record.
pub const CRF: u32 = 18;

/// How a simulated camera's video is written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum VideoForm {
    /// A folder of numbered JPEG frames, `video/<cam>/NNNNNN.jpg`.
    #[default]
    Frames,
    /// One MP4 file, `video/<cam>.mp4`, encoded from those frames ([`encode_folder`]).
    Mp4,
}

impl VideoForm {
    /// `frames` or `mp4`, as workflow.yaml and `jawkit simulate --video` name them.
    pub fn parse(name: &str) -> Result<VideoForm> {
        match name {
            "frames" => Ok(VideoForm::Frames),
            "mp4" => Ok(VideoForm::Mp4),
            other => bail!("video `{other}`: give `frames` or `mp4`"),
        }
    }
}

/// The camera of a frame file `video/<cam>/NNNNNN.jpg`, or `None` for any other path.
pub fn frame_camera(rel: &str) -> Option<&str> {
    let rest = rel.strip_prefix("video/")?;
    let (cam, file) = rest.split_once('/')?;
    (file.ends_with(".jpg") && !file.contains('/')).then_some(cam)
}

/// Collects a capture's JPEG frames in a temporary folder, camera by camera, and encodes each
/// camera's into its MP4 ([`encode_folder`], so the bytes are those `jawkit simulate --video
/// mp4` writes): the `simulate` stage's path to MP4 videos.
pub struct Mp4Frames {
    dir: tempfile::TempDir,
    cameras: std::collections::BTreeSet<String>,
}

impl Mp4Frames {
    /// An empty collection in a new temporary folder.
    pub fn new() -> Result<Mp4Frames> {
        Ok(Mp4Frames {
            dir: tempfile::tempdir().context("creating a temporary folder for the MP4 frames")?,
            cameras: Default::default(),
        })
    }

    /// Takes the file `rel` if it is a frame (`video/<cam>/NNNNNN.jpg`: returns true), else
    /// leaves it to the caller (false).
    pub fn take(&mut self, rel: &str, bytes: &[u8]) -> Result<bool> {
        let Some(cam) = frame_camera(rel) else {
            return Ok(false);
        };
        let path = self.dir.path().join(rel);
        std::fs::create_dir_all(path.parent().expect("video/<cam>/"))?;
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
        self.cameras.insert(cam.to_string());
        Ok(true)
    }

    /// Encodes every camera's frames at `fps`: `(video/<cam>.mp4, bytes)` per camera, in
    /// camera-name order.
    pub fn encode(self, fps: f64) -> Result<Vec<(String, Vec<u8>)>> {
        let mut out = Vec::new();
        for cam in &self.cameras {
            let folder = self.dir.path().join("video").join(cam);
            let file = self.dir.path().join(format!("{cam}.mp4"));
            encode_folder(&folder, &file, fps)
                .with_context(|| format!("encoding camera {cam}'s frames"))?;
            out.push((format!("video/{cam}.mp4"), std::fs::read(&file)?));
        }
        Ok(out)
    }
}

/// Replaces every camera's `video/<cam>/` frame folder of the capture at `out` with
/// `video/<cam>.mp4` at `fps` frames per second.
pub fn encode_videos(out: &Path, cameras: &[String], fps: f64) -> Result<()> {
    for cam in cameras {
        let folder = out.join("video").join(cam);
        let file = out.join("video").join(format!("{cam}.mp4"));
        encode_folder(&folder, &file, fps)
            .with_context(|| format!("encoding {} into {}", folder.display(), file.display()))?;
        std::fs::remove_dir_all(&folder)
            .with_context(|| format!("removing {}", folder.display()))?;
    }
    Ok(())
}

/// Encodes the frames `folder/000000.jpg, 000001.jpg, ...` into the MP4 file `file`.
pub fn encode_folder(folder: &Path, file: &Path, fps: f64) -> Result<()> {
    let name = file.file_name().map(|n| n.to_string_lossy().into_owned());
    let partial = file.with_file_name(format!(".{}.partial", name.unwrap_or_default()));
    let out = tool("ffmpeg")
        .args(["-y", "-framerate", &format!("{fps}"), "-i"])
        .arg(folder.join("%06d.jpg"))
        .args(encoder_args())
        .arg(&partial)
        .output()
        .map_err(|e| missing_program("ffmpeg", e))?;
    if !out.status.success() {
        let _ = std::fs::remove_file(&partial);
        bail!(
            "ffmpeg failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    std::fs::rename(&partial, file).with_context(|| format!("renaming to {}", file.display()))
}

/// ffmpeg's output options: H.264 by libx264 at [`CRF`], bit-exact, single-threaded.
fn encoder_args() -> Vec<String> {
    [
        "-c:v",
        "libx264",
        "-crf",
        &CRF.to_string(),
        "-preset",
        "medium",
        "-pix_fmt",
        "yuv420p",
        "-g",
        "24",
        "-threads",
        "1",
        "-fflags",
        "+bitexact",
        "-flags:v",
        "+bitexact",
        "-map_metadata",
        "-1",
        "-f",
        "mp4",
    ]
    .map(String::from)
    .to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Rgb, RgbImage};

    /// A folder of `n` patterned 48x32 JPEG frames, each 10 grey levels brighter than the last.
    fn frames(dir: &Path, n: u32) {
        std::fs::create_dir_all(dir).unwrap();
        for i in 0..n {
            let img = RgbImage::from_fn(48, 32, |x, y| {
                let v = (40 + 10 * i + (x * 7 + y * 13) % 17) as u8;
                Rgb([v, v / 2, 255 - v])
            });
            img.save(dir.join(format!("{i:06}.jpg"))).unwrap();
        }
    }

    #[test]
    fn frames_are_known_by_path_and_forms_by_name() {
        assert_eq!(frame_camera("video/cam1/000004.jpg"), Some("cam1"));
        assert_eq!(frame_camera("video/cam1.mp4"), None);
        assert_eq!(frame_camera("masks/cam1/upper/000004.png"), None);
        assert_eq!(VideoForm::parse("mp4").unwrap(), VideoForm::Mp4);
        assert!(
            VideoForm::parse("avi")
                .unwrap_err()
                .to_string()
                .contains("`frames` or `mp4`")
        );
    }

    #[test]
    fn collected_frames_encode_to_the_bytes_of_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        frames(&dir.path().join("video/cam0"), 6);
        let folder_mp4 = dir.path().join("cam0.mp4");
        encode_folder(&dir.path().join("video/cam0"), &folder_mp4, 24.0).unwrap();
        let mut m = Mp4Frames::new().unwrap();
        for i in 0..6 {
            let rel = format!("video/cam0/{i:06}.jpg");
            assert!(
                m.take(&rel, &std::fs::read(dir.path().join(&rel)).unwrap())
                    .unwrap()
            );
        }
        assert!(!m.take("masks/cam0/upper/000000.png", b"png").unwrap());
        let out = m.encode(24.0).unwrap();
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].0, "video/cam0.mp4");
        assert_eq!(out[0].1, std::fs::read(&folder_mp4).unwrap());
    }

    #[test]
    fn encoding_is_deterministic_and_decodes_frame_for_frame() {
        let dir = tempfile::tempdir().unwrap();
        frames(&dir.path().join("f"), 20);
        let (a, b) = (dir.path().join("a.mp4"), dir.path().join("b.mp4"));
        encode_folder(&dir.path().join("f"), &a, 24.0).unwrap();
        encode_folder(&dir.path().join("f"), &b, 24.0).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let s = jawkit_capture::video_file::probe(&a).unwrap();
        assert_eq!((s.width, s.height, s.frames), (48, 32, 20));
        assert!((s.fps - 24.0).abs() < 1e-9, "{}", s.fps);
        // Frame 13 decodes close to its JPEG (lossy, 4:2:0: a few grey levels; a neighbour
        // would be 10 levels off).
        let jpeg = image::open(dir.path().join("f/000013.jpg"))
            .unwrap()
            .to_rgb8();
        let mut got = None;
        jawkit_capture::video_file::decode_frames(&a, &s, 13, 1, |k, img| {
            got = Some((k, img.to_rgb8()));
            Ok(())
        })
        .unwrap();
        let (k, img) = got.unwrap();
        assert_eq!(k, 13);
        let diff: f64 = img
            .as_raw()
            .iter()
            .zip(jpeg.as_raw())
            .map(|(&p, &q)| (p as f64 - q as f64).abs())
            .sum::<f64>()
            / img.as_raw().len() as f64;
        assert!(diff < 4.0, "mean abs difference {diff}");
    }
}
