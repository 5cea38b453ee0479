//! The perspective camera: projection, the default three-quarter framing, `--camera` parsing.

use std::str::FromStr;

use glam::{Mat4, Vec3};

use crate::error::{Error, Result};

/// A perspective camera (right-handed, y-up by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view.
    pub fov_y_degrees: f32,
}

/// Vertical field of view of the default camera.
pub const DEFAULT_FOV_Y: f32 = 40.0;
/// Default camera: degrees around "up" from the +z side toward +x.
pub const FRAMING_AZIMUTH: f32 = 35.0;
/// Default camera: degrees above the horizon.
pub const FRAMING_ELEVATION: f32 = 28.0;
/// Default camera: the framed points fill at most this fraction of the frame either way.
pub const FRAMING_FILL: f32 = 0.9;

impl Camera {
    /// A three-quarter view from above of the box `[min, max]` (y up), far enough that every
    /// corner of the box is inside the frame with a margin.
    pub fn framing(min: Vec3, max: Vec3, aspect: f32) -> Camera {
        Camera::framing_up(min, max, aspect, Vec3::Y)
    }

    /// [`Camera::framing`] with another "up" (unit vector).
    pub fn framing_up(min: Vec3, max: Vec3, aspect: f32, up: Vec3) -> Camera {
        let (min, max) = if min.is_finite() && max.is_finite() && min.cmple(max).all() {
            (min, max)
        } else {
            (Vec3::splat(-1.0), Vec3::splat(1.0))
        };
        let corners: Vec<Vec3> = (0..8)
            .map(|i| {
                Vec3::new(
                    if i & 1 == 0 { min.x } else { max.x },
                    if i & 2 == 0 { min.y } else { max.y },
                    if i & 4 == 0 { min.z } else { max.z },
                )
            })
            .collect();
        Camera::framing_points(&corners, aspect, up)
    }

    /// The default camera: looking down at [`FRAMING_ELEVATION`] degrees from
    /// [`FRAMING_AZIMUTH`] degrees around `up` (from the +z side toward +x), aimed and
    /// placed so that every one of `points` is inside the frame, which they fill to
    /// [`FRAMING_FILL`] along their wider direction. Non-finite points are ignored.
    pub fn framing_points(points: &[Vec3], aspect: f32, up: Vec3) -> Camera {
        let up = up.try_normalize().unwrap_or(Vec3::Y);
        let mut points: Vec<Vec3> = points.iter().copied().filter(|p| p.is_finite()).collect();
        if points.is_empty() {
            points.push(Vec3::ZERO);
        }
        let (min, max) = points.iter().fold((points[0], points[0]), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
        // A point or a flat box still gets a sensible distance.
        let least = ((max - min).length() * 0.1).max(0.5);
        let reference = if up.dot(Vec3::X).abs() < 0.9 {
            Vec3::X
        } else {
            Vec3::Z
        };
        let east = (reference - up * reference.dot(up)).normalize();
        let south = east.cross(up);
        let (az, el) = (FRAMING_AZIMUTH.to_radians(), FRAMING_ELEVATION.to_radians());
        // From the target toward the eye.
        let back = (el.cos() * (az.sin() * east + az.cos() * south) + el.sin() * up).normalize();
        let right = up.cross(back).normalize();
        let cam_up = back.cross(right);
        let tan_y = (DEFAULT_FOV_Y.to_radians() * 0.5).tan() * FRAMING_FILL;
        let tan_x = tan_y * aspect.max(1e-3);
        let mut target = (min + max) * 0.5;
        let fit = |target: Vec3| {
            let mut distance = least / tan_y;
            for p in &points {
                let o = *p - target;
                let toward = o.dot(back);
                distance = distance
                    .max(toward + o.dot(right).abs() / tan_x)
                    .max(toward + o.dot(cam_up).abs() / tan_y)
                    .max(toward + least);
            }
            distance
        };
        // Centre the points' projection: move the target by the offset of their screen box.
        for _ in 0..4 {
            let distance = fit(target);
            let (mut lo, mut hi) = (glam::Vec2::splat(f32::MAX), glam::Vec2::splat(f32::MIN));
            for p in &points {
                let o = *p - target;
                let depth = distance - o.dot(back);
                let s = glam::Vec2::new(o.dot(right), o.dot(cam_up)) / depth;
                lo = lo.min(s);
                hi = hi.max(s);
            }
            let mid = (lo + hi) * 0.5 * distance;
            target += right * mid.x + cam_up * mid.y;
        }
        Camera {
            eye: target + back * fit(target),
            target,
            up,
            fov_y_degrees: DEFAULT_FOV_Y,
        }
    }

    /// World to clip space for an image of this aspect ratio (wgpu clip space: depth in
    /// [0, 1], +y up).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let distance = (self.eye - self.target).length().max(1e-6);
        let near = distance * 1e-3;
        let far = distance * 1e4;
        let up = if self.up.cross(self.target - self.eye).length_squared() > 1e-12 {
            self.up.normalize()
        } else {
            // Looking straight along "up": any perpendicular will do.
            (self.target - self.eye).any_orthonormal_vector()
        };
        let proj =
            Mat4::perspective_rh(self.fov_y_degrees.to_radians(), aspect.max(1e-6), near, far);
        proj * Mat4::look_at_rh(self.eye, self.target, up)
    }

    /// Where `world` lands in a `width` x `height` image, in pixels: x to the right, y down,
    /// pixel (i, j) covering [i, i + 1) x [j, j + 1). `None` behind the camera or outside the
    /// depth range (the point may still be outside the image).
    pub fn project(&self, world: Vec3, width: u32, height: u32) -> Option<(f32, f32)> {
        let vp = self.view_proj(width as f32 / height as f32);
        project_clip(vp * world.extend(1.0), width as f32, height as f32)
    }
}

/// Clip space to pixels, `None` outside [0, w] in depth.
pub(crate) fn project_clip(clip: glam::Vec4, width: f32, height: f32) -> Option<(f32, f32)> {
    if !(clip.w > 0.0 && clip.z >= 0.0 && clip.z <= clip.w) {
        return None;
    }
    let x = clip.x / clip.w;
    let y = clip.y / clip.w;
    Some(((x + 1.0) * 0.5 * width, (1.0 - y) * 0.5 * height))
}

fn camera_error(value: &str, allowed: impl Into<String>) -> Error {
    Error::Option {
        option: "--camera".into(),
        value: value.into(),
        allowed: allowed.into(),
    }
}

/// Parses `eye=x,y,z;target=x,y,z[;up=x,y,z][;fov=degrees]` (eye and target required; up
/// defaults to +y, fov to 40).
impl FromStr for Camera {
    type Err = Error;

    fn from_str(s: &str) -> Result<Camera> {
        let mut eye = None;
        let mut target = None;
        let mut up = Vec3::Y;
        let mut fov = DEFAULT_FOV_Y;
        let vec3 = |key: &str, v: &str| -> Result<Vec3> {
            let parts: Vec<&str> = v.split(',').map(str::trim).collect();
            let nums: Vec<f32> = parts
                .iter()
                .filter_map(|p| p.parse::<f32>().ok().filter(|x| x.is_finite()))
                .collect();
            if parts.len() != 3 || nums.len() != 3 {
                return Err(camera_error(
                    s,
                    format!("`{key}={v}` needs three finite numbers x,y,z"),
                ));
            }
            Ok(Vec3::new(nums[0], nums[1], nums[2]))
        };
        for part in s.split(';').map(str::trim).filter(|p| !p.is_empty()) {
            let Some((key, value)) = part.split_once('=') else {
                return Err(camera_error(
                    s,
                    format!("`{part}` is not key=value (keys: eye, target, up, fov)"),
                ));
            };
            let (key, value) = (key.trim(), value.trim());
            match key {
                "eye" => eye = Some(vec3(key, value)?),
                "target" => target = Some(vec3(key, value)?),
                "up" => up = vec3(key, value)?,
                "fov" => {
                    fov = value
                        .parse::<f32>()
                        .ok()
                        .filter(|f| *f > 0.0 && *f < 180.0)
                        .ok_or_else(|| {
                            camera_error(
                                s,
                                format!(
                                    "`fov={value}` needs a vertical field of view in degrees, in (0, 180)"
                                ),
                            )
                        })?
                }
                _ => {
                    return Err(camera_error(
                        s,
                        format!("unknown key `{key}` (keys: eye, target, up, fov)"),
                    ))
                }
            }
        }
        let eye = eye.ok_or_else(|| camera_error(s, "missing `eye=x,y,z`"))?;
        let target = target.ok_or_else(|| camera_error(s, "missing `target=x,y,z`"))?;
        if eye.distance(target) <= 0.0 {
            return Err(camera_error(s, "`eye` and `target` must differ"));
        }
        if up.length() == 0.0 {
            return Err(camera_error(s, "`up` must not be zero"));
        }
        Ok(Camera {
            eye,
            target,
            up: up.normalize(),
            fov_y_degrees: fov,
        })
    }
}

impl std::fmt::Display for Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // `+ 0.0` prints -0 as 0.
        let v = |v: Vec3| format!("{},{},{}", v.x + 0.0, v.y + 0.0, v.z + 0.0);
        write!(
            f,
            "eye={};target={};up={};fov={}",
            v(self.eye),
            v(self.target),
            v(self.up),
            self.fov_y_degrees
        )
    }
}
