#include "localization/model_errors.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "database/database.h"
#include "geometry/alignment.h"
#include "image/camera_models.h"
#include "sfm/model_analyzer.h"  // JsonString
#include "util/error.h"

namespace hddnet {

std::vector<ScaleBinErrors> ReprojectionErrorsByScale(
    const Reconstruction& model, const std::map<std::string, std::vector<float>>& keypoint_scales) {
  std::map<int, std::vector<double>> errors;  // by half-octave index
  for (const auto& [image_id, image] : model.images) {
    const auto scales = keypoint_scales.find(image.name);
    HDDNET_CHECK(scales != keypoint_scales.end(), "image '", image.name,
                 "' of the model has no keypoints in the database");
    HDDNET_CHECK(scales->second.size() == image.points2D.size(), "image '", image.name, "' has ",
                 image.points2D.size(), " 2D points in the model but ", scales->second.size(),
                 " keypoints in the database (not the database the model was built from?)");
    const ModelCamera& camera = model.cameras.at(image.camera_id);
    CheckCameraModelProjection(camera.model_id, camera.params);
    for (size_t i = 0; i < image.points2D.size(); ++i) {
      if (image.point3D_ids[i] == kInvalidPoint3DId) continue;
      const Eigen::Vector3d xc =
          image.pose.R * model.points3D.at(image.point3D_ids[i]).xyz + image.pose.t;
      double x = 0, y = 0;
      CameraModelWorldToImage(camera.model_id, camera.params, xc.x() / xc.z(), xc.y() / xc.z(), &x,
                              &y);
      const double e = (Eigen::Vector2d(x, y) - image.points2D[i]).norm();
      const double s = std::max(scales->second[i], 1e-6f);
      errors[static_cast<int>(std::floor(2 * std::log2(s)))].push_back(e);
    }
  }
  std::vector<ScaleBinErrors> bins;
  for (auto& [k, e] : errors) {
    ScaleBinErrors b;
    b.scale_min = std::pow(2.0, k / 2.0);
    b.scale_max = std::pow(2.0, (k + 1) / 2.0);
    b.observations = static_cast<long>(e.size());
    double sum = 0;
    for (double v : e) sum += v;
    b.mean_px = sum / static_cast<double>(e.size());
    b.median_px = Median(e);
    bins.push_back(b);
  }
  return bins;
}

std::map<std::string, std::vector<float>> ReadKeypointScales(const std::string& database_path) {
  const auto db = Database::OpenReadOnly(database_path);
  std::map<std::string, std::vector<float>> scales;
  for (const ImageRecord& image : db->ReadAllImages()) {
    if (!db->ExistsKeypoints(image.image_id)) continue;
    std::vector<float>& s = scales[image.name];
    for (const FeatureKeypoint& k : db->ReadKeypoints(image.image_id)) s.push_back(k.scale);
  }
  return scales;
}

std::string ScaleBinErrorsToJson(const std::vector<ScaleBinErrors>& bins, int indent) {
  const std::string pad(indent, ' ');
  const std::string close(indent >= 2 ? indent - 2 : 0, ' ');
  std::ostringstream o;
  o.precision(6);
  o << "[";
  for (size_t i = 0; i < bins.size(); ++i)
    o << (i ? ",\n" : "\n") << pad << "{\"scale_min\": " << bins[i].scale_min
      << ", \"scale_max\": " << bins[i].scale_max << ", \"observations\": " << bins[i].observations
      << ", \"mean_px\": " << bins[i].mean_px << ", \"median_px\": " << bins[i].median_px << "}";
  o << (bins.empty() ? "" : "\n" + close) << "]";
  return o.str();
}

std::vector<ImageCameraErrors> PerImageCameras(const Reconstruction& model,
                                               const PoseErrors* errors) {
  std::vector<ImageCameraErrors> out;
  for (const auto& [image_id, image] : model.images) {
    ImageCameraErrors e;
    e.name = image.name;
    const ModelCamera& camera = model.cameras.at(image.camera_id);
    e.camera_model = CameraModelIdToName(camera.model_id);
    e.params = camera.params;
    for (const point3D_t id : image.point3D_ids) e.observations += id != kInvalidPoint3DId;
    if (errors) {
      const auto p = errors->position_errors.find(image.name);
      const auto r = errors->rotation_errors_deg.find(image.name);
      if (p != errors->position_errors.end() && r != errors->rotation_errors_deg.end()) {
        e.has_errors = true;
        e.position_error = p->second;
        e.rotation_error_deg = r->second;
      }
    }
    out.push_back(std::move(e));
  }
  std::sort(out.begin(), out.end(),
            [](const ImageCameraErrors& a, const ImageCameraErrors& b) { return a.name < b.name; });
  return out;
}

std::string ImageCameraErrorsToJson(const std::vector<ImageCameraErrors>& images, int indent) {
  const std::string pad(indent, ' ');
  const std::string close(indent >= 2 ? indent - 2 : 0, ' ');
  std::ostringstream o;
  o.precision(8);
  o << "[";
  for (size_t i = 0; i < images.size(); ++i) {
    const ImageCameraErrors& e = images[i];
    o << (i ? ",\n" : "\n") << pad << "{\"name\": " << JsonString(e.name)
      << ", \"camera_model\": \"" << e.camera_model << "\", \"params\": [";
    for (size_t k = 0; k < e.params.size(); ++k) o << (k ? ", " : "") << e.params[k];
    o << "], \"observations\": " << e.observations;
    if (e.has_errors)
      o << ", \"position_error\": " << e.position_error
        << ", \"rotation_error_deg\": " << e.rotation_error_deg;
    o << "}";
  }
  o << (images.empty() ? "" : "\n" + close) << "]";
  return o.str();
}

}  // namespace hddnet
