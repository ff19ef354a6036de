//! pbrt-v3's projective cameras (perspective and orthographic, with a thin lens), mapping
//! film raster positions to world-space rays exactly as pbrt-v3 does:
//!
//! raster (x right, y down, in pixels of the *full* resolution, crop windows do not change
//! it) -> screen window -> camera space (x right, y up, z forward) -> world.
//!
//! Screen window default: [-a, a] x [-1, 1] for frame aspect ratio a = xres/yres > 1, else
//! [-1, 1] x [-1/a, 1/a]; so `fov` spans the shorter image axis. For the perspective camera a
//! screen point (sx, sy) lies on the camera-space plane z = 1 at (sx tan(fov/2), sy tan(fov/2)).

use crate::diag::{Error, Result};
use crate::geometry::{Mat4, Ray, Vec2, Vec3};
use crate::sampling::warp::concentric_disk;
use crate::sampling::Sampler;
use crate::scene::{CameraDesc, FilmDesc, Projection};

/// Where on the film and on the lens a camera ray starts. `p_film` is in raster pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSample {
    pub p_film: Vec2,
    /// In [0,1)^2; mapped to the lens disk.
    pub p_lens: Vec2,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// tan(fov / 2).
    Perspective { tan_half: f32 },
    Orthographic,
}

#[derive(Clone, Debug)]
pub struct Camera {
    kind: Kind,
    /// Screen window [xmin, xmax, ymin, ymax].
    screen: [f32; 4],
    /// Full film resolution (the raster extent).
    res: Vec2,
    camera_to_world: Mat4,
    lens_radius: f32,
    focal_distance: f32,
}

/// The screen window a camera uses: the declared one, else pbrt-v3's default from the frame
/// aspect ratio.
fn screen_window(cam: &CameraDesc, film: &FilmDesc) -> Result<[f32; 4]> {
    if film.xres == 0 || film.yres == 0 {
        return Err(Error::new("film resolution must be at least 1x1"));
    }
    let frame = cam.frame_aspect_ratio.unwrap_or(film.xres as f32 / film.yres as f32);
    if !(frame.is_finite() && frame > 0.0) {
        return Err(Error::new(format!("camera: frameaspectratio {} must be positive", frame)));
    }
    Ok(cam.screen_window.unwrap_or(if frame > 1.0 {
        [-frame, frame, -1.0, 1.0]
    } else {
        [-1.0, 1.0, -1.0 / frame, 1.0 / frame]
    }))
}

/// The single-view cameras of a multi-view camera ([`crate::scene::MultiView`]), row-major
/// (view `row * cols + col`); a single-view camera gives itself. View (row, col) is the
/// camera moved by its offset o = (ox, oy, 0) in camera space, with the screen window moved
/// by -o / (convergence tan(fov/2)): a camera-space point at depth `convergence` then lands
/// on the same raster position in every view. Each is an ordinary pbrt-v3 camera (what a
/// stock file with that `LookAt` and `screenwindow` declares).
pub fn view_descs(cam: &CameraDesc, film: &FilmDesc) -> Result<Vec<CameraDesc>> {
    let Some(mv) = cam.multiview else { return Ok(vec![cam.clone()]) };
    let Projection::Perspective { fov_deg } = cam.projection else {
        return Err(Error::new("camera: multi-view cameras need the perspective projection"));
    };
    let tan_half = (fov_deg.to_radians() * 0.5).tan();
    let screen = screen_window(cam, film)?;
    let mut out = Vec::with_capacity(mv.count());
    for row in 0..mv.rows {
        for col in 0..mv.cols {
            let ox = (col as f32 - (mv.cols as f32 - 1.0) * 0.5) * mv.spacing;
            let oy = ((mv.rows as f32 - 1.0) * 0.5 - row as f32) * mv.spacing;
            let (sx, sy) = match mv.convergence {
                Some(d) => (ox / (d * tan_half), oy / (d * tan_half)),
                None => (0.0, 0.0),
            };
            let mut v = cam.clone();
            v.multiview = None;
            v.camera_to_world = cam.camera_to_world * Mat4::from_translation(Vec3::new(ox, oy, 0.0));
            v.screen_window = Some([screen[0] - sx, screen[1] - sx, screen[2] - sy, screen[3] - sy]);
            out.push(v);
        }
    }
    Ok(out)
}

impl Camera {
    pub fn new(cam: &CameraDesc, film: &FilmDesc) -> Result<Camera> {
        if cam.multiview.is_some() {
            return Err(Error::new("camera: a multi-view camera is a list of views (camera::view_descs)"));
        }
        let screen = screen_window(cam, film)?;
        if screen.iter().any(|v| !v.is_finite()) || screen[0] == screen[1] || screen[2] == screen[3] {
            return Err(Error::new(format!("camera: degenerate screenwindow {:?}", screen)));
        }
        let kind = match cam.projection {
            Projection::Perspective { fov_deg } => {
                if !(fov_deg > 0.0 && fov_deg < 180.0) {
                    return Err(Error::new(format!("camera: fov {} must be in (0, 180) degrees", fov_deg)));
                }
                Kind::Perspective { tan_half: (fov_deg.to_radians() * 0.5).tan() }
            }
            Projection::Orthographic => Kind::Orthographic,
        };
        if !cam.camera_to_world.is_finite() || cam.camera_to_world.determinant() == 0.0 {
            return Err(Error::new("camera: singular camera transform"));
        }
        Ok(Camera {
            kind,
            screen,
            res: Vec2::new(film.xres as f32, film.yres as f32),
            camera_to_world: cam.camera_to_world,
            lens_radius: cam.lens_radius.max(0.0),
            focal_distance: cam.focal_distance,
        })
    }

    /// The camera position in world space (the pinhole; the lens centre).
    pub fn position(&self) -> Vec3 {
        self.camera_to_world.transform_point3(Vec3::ZERO)
    }

    /// Screen-space point of a raster position (pbrt-v3's ScreenToRaster inverted).
    #[inline]
    fn raster_to_screen(&self, p: Vec2) -> Vec2 {
        let [x0, x1, y0, y1] = self.screen;
        Vec2::new(x0 + p.x / self.res.x * (x1 - x0), y1 - p.y / self.res.y * (y1 - y0))
    }

    /// Camera sample `index` of pixel (x, y): positions `sampler` there and draws the film
    /// position (2D), then the lens position (2D). Every integrator takes its camera rays
    /// from here, so path-traced and VPL images see the same rays. Returns the raster
    /// position and the ray.
    #[inline]
    pub fn pixel_sample_ray(&self, sampler: &mut Sampler, x: i32, y: i32, index: u32) -> (Vec2, Ray) {
        sampler.start_pixel_sample(x, y, index);
        let p_film = Vec2::new(x as f32, y as f32) + sampler.get_2d();
        let p_lens = sampler.get_2d();
        (p_film, self.generate_ray(&CameraSample { p_film, p_lens }))
    }

    /// The world-space ray for a film/lens sample, with a unit direction. pbrt-v3's
    /// cameras weight every ray 1, so no weight is returned.
    #[inline]
    pub fn generate_ray(&self, s: &CameraSample) -> Ray {
        let sp = self.raster_to_screen(s.p_film);
        let (mut o, mut d) = match self.kind {
            Kind::Perspective { tan_half } => {
                (Vec3::ZERO, Vec3::new(sp.x * tan_half, sp.y * tan_half, 1.0).normalize())
            }
            Kind::Orthographic => (Vec3::new(sp.x, sp.y, 0.0), Vec3::Z),
        };
        if self.lens_radius > 0.0 {
            let lens = self.lens_radius * concentric_disk(s.p_lens);
            let ft = self.focal_distance / d.z;
            let focus = o + d * ft;
            // pbrt-v3's orthographic camera puts the lens origin at (lens.x, lens.y, 0),
            // dropping the camera-space x/y: a bug that pbrt-v4 fixed. We keep the offset.
            o = match self.kind {
                Kind::Perspective { .. } => Vec3::new(lens.x, lens.y, 0.0),
                Kind::Orthographic => Vec3::new(o.x + lens.x, o.y + lens.y, 0.0),
            };
            d = (focus - o).normalize();
        }
        let ow = self.camera_to_world.transform_point3(o);
        let dw = self.camera_to_world.transform_vector3(d).normalize();
        Ray::new(ow, dw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desc(projection: Projection) -> CameraDesc {
        CameraDesc { projection, ..Default::default() }
    }
    fn film(x: u32, y: u32) -> FilmDesc {
        FilmDesc { xres: x, yres: y, filename: "a.exr".into(), ..Default::default() }
    }

    #[test]
    fn fov_spans_the_shorter_axis() {
        // 200x100: fov 90 spans the vertical axis; the top-centre ray is 45 degrees up.
        let c = Camera::new(&desc(Projection::Perspective { fov_deg: 90.0 }), &film(200, 100)).unwrap();
        let top = c.generate_ray(&CameraSample { p_film: Vec2::new(100.0, 0.0), p_lens: Vec2::ZERO });
        assert!((top.d - Vec3::new(0.0, 1.0, 1.0).normalize()).length() < 1e-6);
        // Left edge: x = -2 tan(45) = -2 on the z = 1 plane.
        let left = c.generate_ray(&CameraSample { p_film: Vec2::new(0.0, 50.0), p_lens: Vec2::ZERO });
        assert!((left.d - Vec3::new(-2.0, 0.0, 1.0).normalize()).length() < 1e-6);
        // Tall image: fov spans x.
        let c = Camera::new(&desc(Projection::Perspective { fov_deg: 90.0 }), &film(100, 200)).unwrap();
        let right = c.generate_ray(&CameraSample { p_film: Vec2::new(100.0, 100.0), p_lens: Vec2::ZERO });
        assert!((right.d - Vec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-6);
    }

    #[test]
    fn orthographic_maps_screen_window() {
        let mut d = desc(Projection::Orthographic);
        d.screen_window = Some([-2.0, 2.0, -1.0, 1.0]);
        let c = Camera::new(&d, &film(40, 20)).unwrap();
        let r = c.generate_ray(&CameraSample { p_film: Vec2::new(10.0, 15.0), p_lens: Vec2::ZERO });
        assert!((r.o - Vec3::new(-1.0, -0.5, 0.0)).length() < 1e-6);
        assert_eq!(r.d, Vec3::Z);
    }

    #[test]
    fn thin_lens_rays_meet_on_the_focal_plane() {
        let mut d = desc(Projection::Perspective { fov_deg: 40.0 });
        d.lens_radius = 0.1;
        d.focal_distance = 3.0;
        let c = Camera::new(&d, &film(64, 64)).unwrap();
        let pf = Vec2::new(20.0, 40.0);
        let a = c.generate_ray(&CameraSample { p_film: pf, p_lens: Vec2::new(0.1, 0.9) });
        let b = c.generate_ray(&CameraSample { p_film: pf, p_lens: Vec2::new(0.8, 0.3) });
        let pa = a.at((3.0 - a.o.z) / a.d.z);
        let pb = b.at((3.0 - b.o.z) / b.d.z);
        assert!((pa - pb).length() < 1e-5);
        assert_ne!(a.o, b.o);
    }

    #[test]
    fn views_agree_on_the_convergence_plane() {
        use crate::scene::{MultiView, MultiViewKind};
        let mut d = desc(Projection::Perspective { fov_deg: 40.0 });
        d.camera_to_world = Mat4::from_translation(Vec3::new(0.5, -1.0, 2.0)) * Mat4::from_rotation_y(0.3);
        d.multiview = Some(MultiView { kind: MultiViewKind::LightField, cols: 3, rows: 2, spacing: 0.2, convergence: Some(4.0) });
        let f = film(60, 40);
        let views = view_descs(&d, &f).unwrap();
        assert_eq!(views.len(), 6);
        let cams: Vec<Camera> = views.iter().map(|v| Camera::new(v, &f).unwrap()).collect();
        // View (row, col) sits at ((col - 1) 0.2, (0.5 - row) 0.2, 0) in camera space.
        let world = |p: Vec3| d.camera_to_world.transform_point3(p);
        for (v, c) in cams.iter().enumerate() {
            let (row, col) = (v / 3, v % 3);
            let o = Vec3::new((col as f32 - 1.0) * 0.2, (0.5 - row as f32) * 0.2, 0.0);
            assert!((c.position() - world(o)).length() < 1e-5, "view {v}");
        }
        // The ray through a raster position meets the plane z = 4 (camera space) at the same
        // point in every view, and elsewhere the views disagree (parallax).
        let inv = d.camera_to_world.inverse();
        for pf in [Vec2::new(10.0, 7.5), Vec2::new(44.0, 31.0)] {
            let s = CameraSample { p_film: pf, p_lens: Vec2::ZERO };
            let hit = |c: &Camera, z: f32| {
                let r = c.generate_ray(&s);
                let (o, dir) = (inv.transform_point3(r.o), inv.transform_vector3(r.d));
                o + dir * ((z - o.z) / dir.z)
            };
            let p0 = hit(&cams[0], 4.0);
            for c in &cams[1..] {
                assert!((hit(c, 4.0) - p0).length() < 1e-4);
            }
            assert!((hit(&cams[5], 8.0) - hit(&cams[0], 8.0)).length() > 0.1);
        }
        // Parallel views (no convergence): the same direction through a raster position.
        d.multiview = Some(MultiView { kind: MultiViewKind::Stereo, cols: 2, rows: 1, spacing: 0.1, convergence: None });
        let v = view_descs(&d, &f).unwrap();
        let (a, b) = (Camera::new(&v[0], &f).unwrap(), Camera::new(&v[1], &f).unwrap());
        let s = CameraSample { p_film: Vec2::new(13.0, 22.0), p_lens: Vec2::ZERO };
        assert!((a.generate_ray(&s).d - b.generate_ray(&s).d).length() < 1e-6);
        assert!(((a.position() - b.position()).length() - 0.1).abs() < 1e-6);
        // A single-view camera is its own only view; a multi-view one is not a Camera.
        assert!(Camera::new(&d, &f).is_err());
        d.multiview = None;
        assert_eq!(view_descs(&d, &f).unwrap(), vec![d.clone()]);
    }

    #[test]
    fn camera_to_world_applies() {
        let mut d = desc(Projection::Perspective { fov_deg: 60.0 });
        d.camera_to_world = Mat4::from_translation(Vec3::new(1.0, 2.0, 3.0)) * Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        let c = Camera::new(&d, &film(10, 10)).unwrap();
        let r = c.generate_ray(&CameraSample { p_film: Vec2::new(5.0, 5.0), p_lens: Vec2::ZERO });
        assert!((r.o - Vec3::new(1.0, 2.0, 3.0)).length() < 1e-6);
        assert!((r.d - Vec3::Z).length() < 1e-6);
        assert!(Camera::new(&desc(Projection::Perspective { fov_deg: 0.0 }), &film(1, 1)).is_err());
    }
}
