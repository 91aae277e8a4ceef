use super::*;

/// A cube of side `s` centred at the origin (12 triangles).
fn cube(s: f64) -> Mesh {
    let h = s / 2.0;
    let mut obj = String::new();
    for i in 0..8 {
        let c = |b: usize| if i & b != 0 { h } else { -h };
        obj.push_str(&format!("v {} {} {}\n", c(1), c(2), c(4)));
    }
    for f in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        obj.push_str(&format!(
            "f {} {} {}\nf {} {} {}\n",
            f[0], f[1], f[2], f[0], f[2], f[3]
        ));
    }
    Mesh::parse_obj(&obj).unwrap()
}

fn at(x: f64, y: f64, z: f64) -> Pose {
    Pose::new(glam::DQuat::IDENTITY, DVec3::new(x, y, z))
}

#[test]
fn views_are_right_handed_and_look_where_they_say() {
    assert_eq!(OrthoView::SIDE.toward(), DVec3::X);
    assert_eq!(OrthoView::FRONT.toward(), -DVec3::Y);
    let f = Framing::around(DVec2::ZERO, 10.0, 11, 11);
    // +y (posterior) is drawn to the right in the side view, +z up (smaller row).
    let p = f.pixel(&OrthoView::SIDE, DVec3::new(0.0, 5.0, 0.0));
    assert!(
        (p - DVec2::new(5.0 + 5.0 / (10.0 / 11.0), 5.0)).length() < 1e-9,
        "{p}"
    );
    let q = f.pixel(&OrthoView::SIDE, DVec3::new(0.0, 0.0, 1.0));
    assert!(q.y < 5.0);
}

#[test]
fn a_depth_plane_interpolates_its_three_points() {
    let (p, q, r) = (
        DVec3::new(0.0, 0.0, 1.0),
        DVec3::new(4.0, 0.0, 3.0),
        DVec3::new(0.0, 2.0, -1.0),
    );
    let d = DepthPlane::new(p, q, r).unwrap();
    for v in [p, q, r] {
        assert!((d.at(v.x, v.y) - v.z).abs() < 1e-12);
    }
    assert!((d.at(2.0, 1.0) - 1.0).abs() < 1e-12);
    assert!(DepthPlane::new(p, p, r).is_none());
}

#[test]
fn lambert_is_brightest_facing_the_light_and_two_sided() {
    let l = DVec3::Z;
    assert!((lambert(DVec3::Z * 3.0, l) - 1.0).abs() < 1e-6);
    assert!((lambert(-DVec3::Z, l) - 1.0).abs() < 1e-6);
    assert!((lambert(DVec3::X, l) - 0.3).abs() < 1e-6);
    let oblique = lambert(DVec3::new(1.0, 0.0, 1.0), l);
    assert!(oblique > 0.3 && oblique < 1.0);
}

#[test]
fn a_cube_covers_its_area_and_the_nearer_mesh_wins() {
    let c = cube(10.0);
    let view = OrthoView::FRONT;
    // 40 mm over 80 px: 0.5 mm per pixel; the 10 mm cube covers 20 x 20 px.
    let f = Framing::around(DVec2::ZERO, 40.0, 80, 80);
    let red = Layer::opaque(&c, Pose::IDENTITY, [255, 0, 0]);
    let img = render(&view, &f, &[red], [255, 255, 255]);
    let covered = img.rgb.chunks(3).filter(|p| p != &[255, 255, 255]).count();
    assert!((covered as i64 - 400).abs() <= 42, "{covered}");
    // A blue cube 5 mm nearer the viewer (−y), shifted 5 mm right, covers the red one there.
    let blue = Layer::opaque(&c, at(5.0, -5.0, 0.0), [0, 0, 255]);
    let img = render(&view, &f, &[red, blue], [255, 255, 255]);
    let centre = f.pixel(&view, DVec3::new(3.0, 0.0, 0.0));
    let p = img.get(centre.x as u32, centre.y as u32);
    assert!(p[2] > 0 && p[0] == 0, "{p:?}");
    let left = f.pixel(&view, DVec3::new(-3.0, 0.0, 0.0));
    let p = img.get(left.x as u32, left.y as u32);
    assert!(p[0] > 0 && p[2] == 0, "{p:?}");
    // Drawn in the other order, the nearer one still wins.
    let img2 = render(&view, &f, &[blue, red], [255, 255, 255]);
    assert_eq!(
        img2.get(centre.x as u32, centre.y as u32),
        img.get(centre.x as u32, centre.y as u32)
    );
}

#[test]
fn a_translucent_layer_blends_and_an_outline_marks_the_edge() {
    let c = cube(10.0);
    let view = OrthoView::FRONT;
    let f = Framing::around(DVec2::ZERO, 40.0, 80, 80);
    let mut ghost = Layer::opaque(&c, at(0.0, -20.0, 0.0), [0, 0, 255]);
    ghost.alpha = 0.5;
    ghost.outline = Some([0, 0, 0]);
    let solid = Layer::opaque(&c, Pose::IDENTITY, [255, 0, 0]);
    let img = render(&view, &f, &[solid, ghost], [255, 255, 255]);
    let p = img.get(40, 40);
    assert!(
        p[0] > 0 && p[2] > 0,
        "the red cube shows through the blue one: {p:?}"
    );
    // The outline: black on the cube's border (20 px wide, from column 30 to 49), not inside.
    let row: Vec<[u8; 3]> = (0..80).map(|x| img.get(x, 40)).collect();
    let black: Vec<usize> = (0..80).filter(|&x| row[x] == [0, 0, 0]).collect();
    assert_eq!(black.len(), 2, "{black:?}");
    assert!(
        black[0] >= 29 && black[0] <= 31 && black[1] >= 48 && black[1] <= 50,
        "{black:?}"
    );
}

#[test]
fn fitting_frames_every_vertex() {
    let c = cube(10.0);
    let layers = [Layer::opaque(&c, at(100.0, 0.0, 50.0), [9, 9, 9])];
    let f = Framing::fit(&OrthoView::FRONT, &layers, 100, 60, 5);
    for v in &c.positions {
        let p = f.pixel(&OrthoView::FRONT, layers[0].pose.transform_point(*v));
        assert!(
            p.x >= 4.4 && p.x <= 94.6 && p.y >= 4.4 && p.y <= 54.6,
            "{p}"
        );
    }
    let img = render(&OrthoView::FRONT, &f, &layers, [255; 3]);
    let a = render(&OrthoView::FRONT, &f, &layers, [255; 3]);
    assert_eq!(img, a);
}
