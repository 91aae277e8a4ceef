//! Converts capture images (JPEG or PNG) to PNG side by side for a quick look:
//! `cargo run --release -p jawkit-sim --example preview -- OUT.png IMAGE...`

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = &args[0];
    let imgs: Vec<image::RgbImage> = args[1..]
        .iter()
        .map(|p| image::open(p).map(|i| i.to_rgb8()))
        .collect::<Result<_, _>>()?;
    let w: u32 = imgs.iter().map(|i| i.width()).sum();
    let h = imgs.iter().map(|i| i.height()).max().unwrap_or(1);
    let mut sheet = image::RgbImage::new(w, h);
    let mut x0 = 0;
    for img in &imgs {
        image::imageops::replace(&mut sheet, img, x0 as i64, 0);
        x0 += img.width();
    }
    sheet.save(out)?;
    Ok(())
}
