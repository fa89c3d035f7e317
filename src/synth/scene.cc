#include "synth/scene.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <set>
#include <sstream>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>

#include "synth/random.h"
#include "synth/texture.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace synth {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Rotation whose rows are the camera axes (x right, y down, z forward) in world
// coordinates, for a camera at `center` looking at `target`, world y up, rolled by `roll`.
Eigen::Matrix3d LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target, double roll) {
  const Eigen::Vector3d z = (target - center).normalized();
  const Eigen::Vector3d up(0, 1, 0);
  Eigen::Vector3d x = z.cross(up).normalized();
  Eigen::Vector3d y = z.cross(x);
  const double c = std::cos(roll), s = std::sin(roll);
  const Eigen::Vector3d xr = c * x + s * y, yr = -s * x + c * y;
  Eigen::Matrix3d R;
  R.row(0) = xr.transpose();
  R.row(1) = yr.transpose();
  R.row(2) = z.transpose();
  return R;
}

// Bilinear lookup at texture point (tx, ty) (texel centres at i+0.5), clamped to the edge.
inline void SampleBilinear(const cv::Mat& tex, double tx, double ty, float* bgr) {
  const double fx = std::clamp(tx - 0.5, 0.0, tex.cols - 1.0);
  const double fy = std::clamp(ty - 0.5, 0.0, tex.rows - 1.0);
  const int x0 = std::min(static_cast<int>(fx), tex.cols - 1);
  const int y0 = std::min(static_cast<int>(fy), tex.rows - 1);
  const int x1 = std::min(x0 + 1, tex.cols - 1), y1 = std::min(y0 + 1, tex.rows - 1);
  const float ax = static_cast<float>(fx - x0), ay = static_cast<float>(fy - y0);
  const cv::Vec3b* r0 = tex.ptr<cv::Vec3b>(y0);
  const cv::Vec3b* r1 = tex.ptr<cv::Vec3b>(y1);
  for (int c = 0; c < 3; ++c) {
    const float top = r0[x0][c] + ax * (r0[x1][c] - r0[x0][c]);
    const float bottom = r1[x0][c] + ax * (r1[x1][c] - r1[x0][c]);
    bgr[c] = top + ay * (bottom - top);
  }
}

// A quad prepared for one camera: every quantity of the ray/quad intersection is affine
// in the image point (x, y), because the ray direction d = R^T K^-1 (x, y, 1) is.
// With d's camera z equal to 1 the ray parameter s is the depth.
struct PreparedQuad {
  Eigen::Vector3d nd, ad, bd;  // coefficients of (1, x, y) for n.d, uu.d, vv.d
  double num = 0;              // n.(O - C): s = num / (n.d)
  double a0 = 0, b0 = 0;       // (C - O).uu, (C - O).vv
};

struct PreparedCamera {
  Eigen::Vector3d center;
  Eigen::Vector3d d0, dx, dy;  // d = d0 + x dx + y dy
  std::vector<PreparedQuad> quads;
};

PreparedCamera Prepare(const Scene& scene, const SceneCamera& camera) {
  PreparedCamera p;
  const Eigen::Matrix3d M = camera.R.transpose() * camera.K.inverse();
  p.center = ProjectionCenter(camera.R, camera.t);
  p.dx = M.col(0);
  p.dy = M.col(1);
  p.d0 = M.col(2);
  for (const TexturedQuad& q : scene.quads) {
    const Eigen::Vector3d n = q.u_axis.cross(q.v_axis);
    const Eigen::Vector3d uu = q.u_axis / q.u_axis.squaredNorm();
    const Eigen::Vector3d vv = q.v_axis / q.v_axis.squaredNorm();
    PreparedQuad pq;
    pq.nd = Eigen::Vector3d(n.dot(p.d0), n.dot(p.dx), n.dot(p.dy));
    pq.ad = Eigen::Vector3d(uu.dot(p.d0), uu.dot(p.dx), uu.dot(p.dy));
    pq.bd = Eigen::Vector3d(vv.dot(p.d0), vv.dot(p.dx), vv.dot(p.dy));
    pq.num = n.dot(q.origin - p.center);
    pq.a0 = (p.center - q.origin).dot(uu);
    pq.b0 = (p.center - q.origin).dot(vv);
    p.quads.push_back(pq);
  }
  return p;
}

struct Hit {
  int quad = -1;
  double s = std::numeric_limits<double>::infinity();
  double a = 0, b = 0;
};

inline Hit Intersect(const PreparedCamera& p, double x, double y) {
  Hit hit;
  for (size_t i = 0; i < p.quads.size(); ++i) {
    const PreparedQuad& q = p.quads[i];
    const double den = q.nd[0] + x * q.nd[1] + y * q.nd[2];
    if (std::abs(den) < 1e-12) continue;  // ray parallel to the plane
    const double s = q.num / den;
    if (!(s > 1e-9) || s >= hit.s) continue;
    const double a = q.a0 + s * (q.ad[0] + x * q.ad[1] + y * q.ad[2]);
    if (a < 0 || a > 1) continue;
    const double b = q.b0 + s * (q.bd[0] + x * q.bd[1] + y * q.bd[2]);
    if (b < 0 || b > 1) continue;
    hit.quad = static_cast<int>(i);
    hit.s = s;
    hit.a = a;
    hit.b = b;
  }
  return hit;
}

void AddQuad(Scene* scene, const SceneOptions& options, const std::string& name,
             const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  TexturedQuad q;
  q.name = name;
  q.origin = origin;
  q.u_axis = u;
  q.v_axis = v;
  // Texture resolution proportional to the quad's size, within sane bounds.
  const auto texels = [&](double length) {
    return std::clamp(static_cast<int>(std::lround(length * options.texels_per_unit)), 16, 4096);
  };
  const uint32_t tex_seed = MixSeed(options.seed, 100 + scene->quads.size());
  q.texture = MakeTexture(texels(u.norm()), texels(v.norm()), tex_seed);
  scene->quads.push_back(std::move(q));
}

// A box standing on the ground: centre (cx, cz) of its footprint, size (sx, sy, sz),
// rotated by `yaw` about the vertical. Adds its four sides and top (textures upright).
void AddBox(Scene* scene, const SceneOptions& options, const std::string& name, double cx,
            double cz, double sx, double sy, double sz, double yaw) {
  const Eigen::Vector3d c(cx, 0, cz);
  const Eigen::Vector3d ex(std::cos(yaw), 0, -std::sin(yaw)), ez(std::sin(yaw), 0, std::cos(yaw));
  const Eigen::Vector3d ey(0, 1, 0);
  const Eigen::Vector3d top = sy * ey, down = -sy * ey;
  AddQuad(scene, options, name + "_front", c + sz / 2 * ez - sx / 2 * ex + top, sx * ex, down);
  AddQuad(scene, options, name + "_back", c - sz / 2 * ez + sx / 2 * ex + top, -sx * ex, down);
  AddQuad(scene, options, name + "_right", c + sx / 2 * ex + sz / 2 * ez + top, -sz * ez, down);
  AddQuad(scene, options, name + "_left", c - sx / 2 * ex - sz / 2 * ez + top, sz * ez, down);
  AddQuad(scene, options, name + "_top", c - sx / 2 * ex - sz / 2 * ez + top, sx * ex, sz * ez);
}

}  // namespace

void SceneOptions::Check() const {
  HDDNET_CHECK(num_images >= 1, "SceneOptions: num_images must be >= 1, got ", num_images);
  HDDNET_CHECK(width >= 16 && height >= 16 && width <= 16384 && height <= 16384,
               "SceneOptions: width and height must be in [16, 16384], got ", width, "x", height);
  HDDNET_CHECK(focal > 0 && std::isfinite(focal), "SceneOptions: focal must be > 0, got ", focal);
  HDDNET_CHECK(arc_degrees >= 0 && arc_degrees <= 180,
               "SceneOptions: arc_degrees must be in [0, 180], got ", arc_degrees);
  HDDNET_CHECK(camera_distance >= 3 && camera_distance <= 12,
               "SceneOptions: camera_distance must be in [3, 12] (inside the walls), got ",
               camera_distance);
  HDDNET_CHECK(height_jitter >= 0 && height_jitter <= 1,
               "SceneOptions: height_jitter must be in [0, 1], got ", height_jitter);
  HDDNET_CHECK(texels_per_unit >= 4 && texels_per_unit <= 1000,
               "SceneOptions: texels_per_unit must be in [4, 1000], got ", texels_per_unit);
  HDDNET_CHECK(brightness_jitter >= 0 && brightness_jitter < 0.5,
               "SceneOptions: brightness_jitter must be in [0, 0.5), got ", brightness_jitter);
  HDDNET_CHECK(supersampling >= 1 && supersampling <= 8,
               "SceneOptions: supersampling must be in [1, 8], got ", supersampling);
  std::set<int> seen;
  for (const std::vector<int>* list : {&constant_views, &unrelated_views})
    for (const int i : *list) {
      HDDNET_CHECK(i >= 0 && i < num_images, "SceneOptions: view index ", i,
                   " of constant_views / unrelated_views is not in [0, ", num_images, ")");
      HDDNET_CHECK(seen.insert(i).second, "SceneOptions: view ", i,
                   " is listed twice in constant_views / unrelated_views");
    }
}

Scene BuildScene(const SceneOptions& options) {
  options.Check();
  Scene scene;
  scene.width = options.width;
  scene.height = options.height;
  scene.supersampling = options.supersampling;

  // Geometry (world units ~ metres, y up): a room open towards the cameras, with boxes in
  // front of the back wall, so that views see several planes at different depths and
  // orientations (a single plane would make SfM degenerate).
  using V = Eigen::Vector3d;
  AddQuad(&scene, options, "ground", V(-9, 0, -3.5), V(18, 0, 0), V(0, 0, 10));
  AddQuad(&scene, options, "back_wall", V(-6, 5, -3.5), V(12, 0, 0), V(0, -5, 0));
  AddQuad(&scene, options, "left_wall", V(-8.5, 5, 2.5), V(2.5, 0, -6), V(0, -5, 0));
  AddQuad(&scene, options, "right_wall", V(6, 5, -3.5), V(2.5, 0, 6), V(0, -5, 0));
  AddBox(&scene, options, "box_a", -1.8, -1.2, 1.4, 1.1, 1.2, 25 * kPi / 180);
  AddBox(&scene, options, "box_b", 1.6, -0.4, 1.0, 1.6, 1.0, -35 * kPi / 180);
  AddBox(&scene, options, "box_c", 0.1, 1.3, 0.8, 0.6, 0.8, 10 * kPi / 180);

  const V target(0, 1.0, -1.0);
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = K(1, 1) = options.focal;
  K(0, 2) = options.width / 2.0;  // principal point at the image centre (COLMAP convention)
  K(1, 2) = options.height / 2.0;
  for (int i = 0; i < options.num_images; ++i) {
    // Each camera has its own random stream, so camera i is the same whatever num_images.
    Random rng(MixSeed(options.seed, 1000 + i));
    const double frac = options.num_images == 1 ? 0.5 : i / (options.num_images - 1.0);
    const double theta = (frac - 0.5) * options.arc_degrees * kPi / 180;
    const V center = target + options.camera_distance * V(std::sin(theta), 0, std::cos(theta)) +
                     V(0, 0.6 + rng.Uniform(-1, 1) * options.height_jitter, 0);
    const V look_at = target + V(rng.Uniform(-0.15, 0.15), rng.Uniform(-0.15, 0.15), 0);
    SceneCamera cam;
    std::ostringstream name;
    name << "image_" << std::setw(3) << std::setfill('0') << i << ".jpg";
    cam.name = name.str();
    cam.K = K;
    cam.R = LookAt(center, look_at, rng.Uniform(-2, 2) * kPi / 180);
    cam.t = -cam.R * center;
    cam.gain = 1 + rng.Uniform(-1, 1) * options.brightness_jitter;
    cam.offset = rng.Uniform(-40, 40) * options.brightness_jitter;
    scene.cameras.push_back(cam);
  }
  return scene;
}

cv::Mat RenderView(const Scene& scene, size_t camera_index) {
  HDDNET_CHECK(camera_index < scene.cameras.size(), "RenderView: camera ", camera_index,
               " out of range (", scene.cameras.size(), " cameras)");
  HDDNET_CHECK(scene.width > 0 && scene.height > 0 && scene.supersampling >= 1,
               "RenderView: bad scene size ", scene.width, "x", scene.height);
  const SceneCamera& camera = scene.cameras[camera_index];
  const PreparedCamera prepared = Prepare(scene, camera);
  const int S = scene.supersampling;
  const float norm = 1.0f / (S * S);
  cv::Mat image(scene.height, scene.width, CV_8UC3);
  for (int v = 0; v < scene.height; ++v) {
    cv::Vec3b* row = image.ptr<cv::Vec3b>(v);
    for (int u = 0; u < scene.width; ++u) {
      float sum[3] = {0, 0, 0};
      for (int j = 0; j < S; ++j) {
        // Sub-sample positions evenly inside the pixel [u, u+1) x [v, v+1).
        const double y = v + (j + 0.5) / S;
        for (int i = 0; i < S; ++i) {
          const double x = u + (i + 0.5) / S;
          const Hit hit = Intersect(prepared, x, y);
          float bgr[3];
          if (hit.quad < 0) {
            for (int c = 0; c < 3; ++c) bgr[c] = scene.background[c];
          } else {
            const cv::Mat& tex = scene.quads[hit.quad].texture;
            SampleBilinear(tex, hit.a * tex.cols, hit.b * tex.rows, bgr);
          }
          for (int c = 0; c < 3; ++c) sum[c] += bgr[c];
        }
      }
      for (int c = 0; c < 3; ++c) {
        row[u][c] = cv::saturate_cast<uchar>(camera.gain * sum[c] * norm + camera.offset);
      }
    }
  }
  return image;
}

std::vector<SceneView> RenderScene(const Scene& scene) {
  std::vector<SceneView> views;
  for (size_t i = 0; i < scene.cameras.size(); ++i) {
    const SceneCamera& cam = scene.cameras[i];
    views.push_back(SceneView{cam.name, RenderView(scene, i), cam.K, cam.R, cam.t});
  }
  return views;
}

std::vector<SceneView> RenderScene(const SceneOptions& options) {
  std::vector<SceneView> views = RenderScene(BuildScene(options));
  for (const int i : options.constant_views) views[i].image.setTo(cv::Scalar(128, 128, 128));
  for (size_t k = 0; k < options.unrelated_views.size(); ++k) {
    SceneOptions other = options;
    other.constant_views.clear();
    other.unrelated_views.clear();
    other.seed = options.seed + 7919 * static_cast<uint32_t>(k + 1);  // a prime stride
    const int i = options.unrelated_views[k];
    views[i].image = RenderView(BuildScene(other), static_cast<size_t>(i));
  }
  return views;
}

RayHit CastRay(const Scene& scene, const SceneCamera& camera, const Eigen::Vector2d& xy) {
  const PreparedCamera prepared = Prepare(scene, camera);
  const Hit hit = Intersect(prepared, xy.x(), xy.y());
  RayHit out;
  if (hit.quad < 0) return out;
  out.quad = hit.quad;
  out.depth = hit.s;
  out.point = prepared.center + hit.s * (prepared.d0 + xy.x() * prepared.dx + xy.y() * prepared.dy);
  return out;
}

Eigen::Vector2d Project(const Eigen::Matrix3d& K, const Eigen::Matrix3d& R,
                        const Eigen::Vector3d& t, const Eigen::Vector3d& X) {
  const Eigen::Vector3d x = K * (R * X + t);
  return x.hnormalized();
}

Eigen::Matrix3d FundamentalMatrix(const Eigen::Matrix3d& K1, const Eigen::Matrix3d& R1,
                                  const Eigen::Vector3d& t1, const Eigen::Matrix3d& K2,
                                  const Eigen::Matrix3d& R2, const Eigen::Vector3d& t2) {
  // x2_cam = R x1_cam + t with R = R2 R1^T, t = t2 - R t1; E = [t]x R.
  const Eigen::Matrix3d R = R2 * R1.transpose();
  const Eigen::Vector3d t = t2 - R * t1;
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  return K2.inverse().transpose() * (tx * R) * K1.inverse();
}

double SampsonDistance(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2) {
  const Eigen::Vector3d h1 = x1.homogeneous(), h2 = x2.homogeneous();
  const Eigen::Vector3d Fx1 = F * h1, Ftx2 = F.transpose() * h2;
  const double e = h2.dot(Fx1);
  const double den = Fx1.x() * Fx1.x() + Fx1.y() * Fx1.y() + Ftx2.x() * Ftx2.x() +
                     Ftx2.y() * Ftx2.y();
  return den > 0 ? std::abs(e) / std::sqrt(den) : std::numeric_limits<double>::infinity();
}

void WriteScene(const std::vector<SceneView>& views, const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "images", ec);
  HDDNET_CHECK(!ec, "WriteScene: cannot create folder '", dir, "/images': ", ec.message());
  fs::create_directories(fs::path(dir) / "sparse_gt", ec);
  HDDNET_CHECK(!ec, "WriteScene: cannot create folder '", dir, "/sparse_gt': ", ec.message());

  std::ostringstream cams;
  cams << "# hddnet synthetic scene: ground-truth cameras, one line per image in images/:\n"
       << "#   NAME fx fy cx cy R11 R12 R13 R21 R22 R23 R31 R32 R33 t1 t2 t3\n"
       << "# World-to-camera x_cam = R * X + t (R row-major); a point projects to\n"
       << "# (fx * x/z + cx, fy * y/z + cy) in COLMAP's pixel convention: the upper-left image\n"
       << "# corner is (0,0), the centre of the first pixel is (0.5,0.5). World y is up.\n";
  // COLMAP text model: one PINHOLE camera per distinct intrinsics, images in order.
  std::ostringstream colmap_cams, colmap_images;
  colmap_cams << "# Camera list with one line of data per camera:\n"
              << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  colmap_images << "# Image list with two lines of data per image:\n"
                << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
                << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  // Camera centres in the format of `colmap model_aligner --ref_images_path`.
  std::ostringstream centers;
  std::vector<std::pair<Eigen::Matrix3d, cv::Size>> intrinsics;
  for (size_t i = 0; i < views.size(); ++i) {
    const SceneView& v = views[i];
    HDDNET_CHECK(!v.name.empty() && v.name.find_first_of(" \t\n/") == std::string::npos,
                 "WriteScene: bad image name '", v.name, "' (no spaces or slashes)");
    HDDNET_CHECK(!v.image.empty(), "WriteScene: image '", v.name, "' is empty");
    const std::string path = (fs::path(dir) / "images" / v.name).string();
    HDDNET_CHECK(cv::imwrite(path, v.image, {cv::IMWRITE_JPEG_QUALITY, 95}),
                 "WriteScene: cannot write image '", path, "'");
    cams << v.name << ' ' << FormatDouble(v.K(0, 0)) << ' ' << FormatDouble(v.K(1, 1)) << ' '
         << FormatDouble(v.K(0, 2)) << ' ' << FormatDouble(v.K(1, 2));
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) cams << ' ' << FormatDouble(v.R(r, c));
    }
    for (int r = 0; r < 3; ++r) cams << ' ' << FormatDouble(v.t(r));
    cams << '\n';
    const Eigen::Vector3d center = ProjectionCenter(v.R, v.t);
    centers << v.name << ' ' << FormatDouble(center.x()) << ' ' << FormatDouble(center.y()) << ' '
            << FormatDouble(center.z()) << '\n';

    const cv::Size size = v.image.size();
    size_t camera_id = 0;
    while (camera_id < intrinsics.size() &&
           !(intrinsics[camera_id].first == v.K && intrinsics[camera_id].second == size)) {
      ++camera_id;
    }
    if (camera_id == intrinsics.size()) {
      intrinsics.emplace_back(v.K, size);
      colmap_cams << camera_id + 1 << " PINHOLE " << size.width << ' ' << size.height << ' '
                  << FormatDouble(v.K(0, 0)) << ' ' << FormatDouble(v.K(1, 1)) << ' '
                  << FormatDouble(v.K(0, 2)) << ' ' << FormatDouble(v.K(1, 2)) << '\n';
    }
    Eigen::Quaterniond q(v.R);
    if (q.w() < 0) q.coeffs() *= -1;  // the same rotation; w >= 0 reads better
    colmap_images << i + 1 << ' ' << FormatDouble(q.w()) << ' ' << FormatDouble(q.x()) << ' '
                  << FormatDouble(q.y()) << ' ' << FormatDouble(q.z()) << ' '
                  << FormatDouble(v.t.x()) << ' ' << FormatDouble(v.t.y()) << ' '
                  << FormatDouble(v.t.z()) << ' ' << camera_id + 1 << ' ' << v.name << "\n\n";
  }
  WriteFileAtomic((fs::path(dir) / "cameras.txt").string(), cams.str());
  WriteFileAtomic((fs::path(dir) / "camera_centers.txt").string(), centers.str());
  WriteFileAtomic((fs::path(dir) / "sparse_gt" / "cameras.txt").string(), colmap_cams.str());
  WriteFileAtomic((fs::path(dir) / "sparse_gt" / "images.txt").string(), colmap_images.str());
  WriteFileAtomic((fs::path(dir) / "sparse_gt" / "points3D.txt").string(),
                  "# 3D point list with one line of data per point: none (cameras only)\n");
}

std::vector<SceneView> ReadSceneCameras(const std::string& cameras_txt) {
  std::vector<SceneView> views;
  ForEachDataLine(cameras_txt, [&](const std::string& line, int line_number) {
    std::istringstream ls(line);
    SceneView v;
    double fx, fy, cx, cy;
    ls >> v.name >> fx >> fy >> cx >> cy;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) ls >> v.R(r, c);
    }
    for (int r = 0; r < 3; ++r) ls >> v.t(r);
    std::string extra;
    HDDNET_CHECK(ls && !(ls >> extra), "file '", cameras_txt, "', line ", line_number,
                 ": expected NAME fx fy cx cy R11..R33 t1 t2 t3 (17 fields)");
    v.K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    views.push_back(std::move(v));
  });
  return views;
}

}  // namespace synth
}  // namespace hddnet
