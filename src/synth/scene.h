#pragma once
// A synthetic multi-view scene with exact ground truth: textured planar quads (ground,
// back wall, two slanted side walls, boxes) seen from cameras on an arc, rendered by ray
// casting. For demos on machines without datasets and for tests of extraction, matching
// and SfM.
//
// Conventions (COLMAP's):
//  - world-to-camera: x_cam = R * X + t; camera axes x right, y down, z forward;
//  - image points: the upper-left image corner is (0,0) and the centre of pixel (u,v)
//    of the array (column u, row v) is the image point (u+0.5, v+0.5), so a pixel's
//    ray goes through K^-1 * (u+0.5, v+0.5, 1). OpenCV keypoints (origin at the first
//    pixel centre) need +0.5 before they are compared with Project().
//  - the world has y up; the ground is the plane y = 0.
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

namespace hddnet {
namespace synth {

struct SceneOptions {
  int num_images = 8;
  int width = 640, height = 480;
  // Pinhole focal length in pixels (fx = fy); the principal point is the image centre.
  double focal = 560;
  uint32_t seed = 7;
  // Cameras lie on a horizontal arc of this angle around the scene centre.
  double arc_degrees = 40;
  // Distance of the cameras from the point they look at (world units, ~metres).
  double camera_distance = 7;
  // Random variation of the camera heights (+- this, world units): breaks the symmetry.
  double height_jitter = 0.3;
  // Texture resolution on the quads, texels per world unit.
  double texels_per_unit = 160;
  // Per-view brightness change: gain in [1 - x, 1 + x], offset in [-40x, 40x] grey levels.
  double brightness_jitter = 0.12;
  // Antialiasing: samples per pixel along each axis (2 gives 2x2 supersampling).
  int supersampling = 2;
  // Partial data, as real captures have it (the ground-truth cameras stay the scene's):
  // views rendered as one constant grey (no keypoints), and views replaced by the same
  // camera's view of another scene (each its own seed: it matches nothing, not even
  // another unrelated view). Indices into the views, disjoint.
  std::vector<int> constant_views, unrelated_views;

  void Check() const;
};

// A textured rectangle X(a, b) = origin + a * u_axis + b * v_axis, a, b in [0, 1], with
// u_axis orthogonal to v_axis. Texture coordinates follow the image convention: texel
// (i, j) (column i, row j) covers a in [i/W, (i+1)/W], b in [j/H, (j+1)/H], so the texture
// point (tx, ty) = (a * W, b * H) and texel centres are at (i+0.5, j+0.5).
struct TexturedQuad {
  std::string name;
  Eigen::Vector3d origin, u_axis, v_axis;
  cv::Mat texture;  // CV_8UC3

  Eigen::Vector3d PointAt(double a, double b) const { return origin + a * u_axis + b * v_axis; }
  // The 3D point at texture point (tx, ty), e.g. (i+0.5, j+0.5) for texel (i, j).
  Eigen::Vector3d TexturePoint(double tx, double ty) const {
    return PointAt(tx / texture.cols, ty / texture.rows);
  }
  Eigen::Vector3d Normal() const { return u_axis.cross(v_axis).normalized(); }
};

struct SceneCamera {
  std::string name;  // image file name, e.g. "image_000.jpg"
  Eigen::Matrix3d K, R;
  Eigen::Vector3d t;
  // Photometric change of this view: value = gain * radiance + offset.
  double gain = 1, offset = 0;
};

// Copies share the textures' pixels (cv::Mat): clone a texture before editing it in a copy.
struct Scene {
  int width = 0, height = 0;
  int supersampling = 2;
  std::vector<TexturedQuad> quads;
  std::vector<SceneCamera> cameras;
  cv::Vec3b background{200, 190, 180};  // BGR, for rays that hit nothing
};

struct SceneView {
  std::string name;  // image file name, e.g. "image_000.jpg"
  cv::Mat image;     // CV_8UC3 BGR
  Eigen::Matrix3d K;
  Eigen::Matrix3d R;
  Eigen::Vector3d t;  // world-to-camera x_cam = R X + t
};

// Geometry, textures and cameras, without rendering (tests edit textures before rendering).
Scene BuildScene(const SceneOptions& options);
// Renders camera `camera_index` of `scene`: per-pixel ray casting against the quads
// (nearest hit), bilinear texture lookup, supersampling, the camera's brightness change.
cv::Mat RenderView(const Scene& scene, size_t camera_index);
std::vector<SceneView> RenderScene(const Scene& scene);
// With the options' constant and unrelated views applied.
std::vector<SceneView> RenderScene(const SceneOptions& options);

struct RayHit {
  int quad = -1;  // index into Scene::quads, -1 for no hit
  double depth = 0;  // z in the camera frame
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
};
// What the ray through image point `xy` (COLMAP convention) of `camera` hits first.
RayHit CastRay(const Scene& scene, const SceneCamera& camera, const Eigen::Vector2d& xy);

// Image point (COLMAP convention) of world point X. Meaningless for points behind the
// camera: check Depth() > 0 first.
Eigen::Vector2d Project(const Eigen::Matrix3d& K, const Eigen::Matrix3d& R,
                        const Eigen::Vector3d& t, const Eigen::Vector3d& X);
inline double Depth(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Eigen::Vector3d& X) {
  return (R * X + t).z();
}
inline Eigen::Vector3d ProjectionCenter(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  return -R.transpose() * t;
}
// F such that x2^T F x1 = 0 for homogeneous image points (COLMAP convention) x1 in view 1
// and x2 in view 2 of the same 3D point.
Eigen::Matrix3d FundamentalMatrix(const Eigen::Matrix3d& K1, const Eigen::Matrix3d& R1,
                                  const Eigen::Vector3d& t1, const Eigen::Matrix3d& K2,
                                  const Eigen::Matrix3d& R2, const Eigen::Vector3d& t2);
// Sampson distance (pixels) of the correspondence x1 <-> x2 under F.
double SampsonDistance(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2);

// Writes dir/images/NAME (JPEG, quality 95; NAME is SceneView::name, e.g. image_000.jpg),
// dir/cameras.txt (one line per image: NAME fx fy cx cy R11..R33 t1 t2 t3, world-to-camera,
// COLMAP pixel convention; its header says so), dir/camera_centers.txt ("NAME X Y Z", the
// input of `colmap model_aligner --ref_images_path`, to compare an SfM result with the
// truth) and the cameras as a COLMAP text model in dir/sparse_gt/ (cameras.txt, images.txt,
// empty points3D.txt; image ids in view order, one PINHOLE camera per distinct K and size).
// Creates the folders; throws Error naming the file that could not be written.
void WriteScene(const std::vector<SceneView>& views, const std::string& dir);
// Reads dir/cameras.txt as written by WriteScene (images are not loaded).
std::vector<SceneView> ReadSceneCameras(const std::string& cameras_txt);

}  // namespace synth
}  // namespace hddnet
