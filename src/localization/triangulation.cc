#include "localization/triangulation.h"

#include <algorithm>
#include <filesystem>
#include <map>

#include "database/database.h"
#include "image/camera_models.h"
#include "sfm/colmap_runner.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

namespace fs = std::filesystem;

std::vector<ReferenceImage> ReadReferenceImages(const std::string& reference_path,
                                                const std::string& intrinsics_path) {
  HDDNET_CHECK(fs::exists(reference_path), "reference model ", reference_path, " does not exist");
  std::map<std::string, ImageIntrinsics> intrinsics;
  if (!intrinsics_path.empty()) {
    for (ImageIntrinsics& i : ReadIntrinsicsList(intrinsics_path)) intrinsics[i.name] = i;
  }
  std::vector<ReferenceImage> out;
  if (fs::is_regular_file(reference_path)) {
    HDDNET_CHECK(EndsWithCaseInsensitive(reference_path, ".nvm"), "reference model ",
                 reference_path, ": expected an .nvm file or a COLMAP model folder");
    HDDNET_CHECK(!intrinsics_path.empty(), "reference model ", reference_path,
                 ": an NVM model needs the intrinsics list of its images (--intrinsics_path)");
    for (const NvmCamera& c : ReadNvmCameras(reference_path)) {
      const auto it = intrinsics.find(c.name);
      HDDNET_CHECK(it != intrinsics.end(), "reference image '", c.name, "' of ", reference_path,
                   " is not in the intrinsics list ", intrinsics_path);
      out.push_back({it->second, c.pose});
    }
  } else {
    const Reconstruction model = ReadColmapModel(reference_path);
    for (const auto& [id, image] : model.images) {
      ReferenceImage r;
      r.pose = image.pose;
      const auto it = intrinsics.find(image.name);
      if (it != intrinsics.end()) {
        r.intrinsics = it->second;
      } else {
        HDDNET_CHECK(intrinsics_path.empty(), "reference image '", image.name, "' of ",
                     reference_path, " is not in the intrinsics list ", intrinsics_path);
        const ModelCamera& camera = model.cameras.at(image.camera_id);
        r.intrinsics = {image.name, camera.model_id, camera.width, camera.height, camera.params};
      }
      out.push_back(r);
    }
  }
  HDDNET_CHECK(!out.empty(), "reference model ", reference_path, " has no images");
  std::sort(out.begin(), out.end(), [](const ReferenceImage& a, const ReferenceImage& b) {
    return a.intrinsics.name < b.intrinsics.name;
  });
  return out;
}

Reconstruction BuildEmptyReferenceModel(const Database& database,
                                        const std::vector<ReferenceImage>& references,
                                        const std::vector<ImageIntrinsics>& other_cameras) {
  Reconstruction model;
  std::map<camera_t, std::string> camera_owner;  // the image that set each camera
  auto add_camera = [&](const ImageIntrinsics& in) -> ImageRecord {
    const auto record = database.ReadImageWithName(in.name);
    HDDNET_CHECK(record, "image '", in.name, "' is not in the database ", database.path());
    const auto db_camera = database.ReadCamera(record->camera_id);
    HDDNET_CHECK(db_camera, "image '", in.name, "' names camera ", record->camera_id,
                 ", which is not in the database ", database.path());
    HDDNET_CHECK(db_camera->width == in.width && db_camera->height == in.height, "image '",
                 in.name, "': the intrinsics give ", in.width, "x", in.height,
                 " but the database camera is ", db_camera->width, "x", db_camera->height);
    ModelCamera c;
    c.camera_id = record->camera_id;
    c.model_id = in.model_id;
    c.width = in.width;
    c.height = in.height;
    c.params = in.params;
    const auto [it, inserted] = model.cameras.emplace(c.camera_id, c);
    if (inserted) {
      camera_owner[c.camera_id] = in.name;
    } else {
      HDDNET_CHECK(it->second.model_id == c.model_id && it->second.params == c.params,
                   "images '", camera_owner[c.camera_id], "' and '", in.name,
                   "' share database camera ", c.camera_id,
                   " but have different intrinsics: extract them with one camera per image");
    }
    return *record;
  };
  for (const ReferenceImage& r : references) {
    const ImageRecord record = add_camera(r.intrinsics);
    ModelImage image;
    image.image_id = record.image_id;
    image.name = r.intrinsics.name;
    image.camera_id = record.camera_id;
    image.pose = r.pose;
    HDDNET_CHECK(model.images.emplace(image.image_id, image).second, "reference image '",
                 image.name, "' is listed twice");
  }
  for (const ImageIntrinsics& i : other_cameras) add_camera(i);
  return model;
}

int WriteKnownIntrinsics(Database* database, const std::vector<ImageIntrinsics>& intrinsics) {
  // The checks (presence, size, one intrinsics per shared camera) are the empty model's.
  const Reconstruction cameras = BuildEmptyReferenceModel(*database, {}, intrinsics);
  Database::Transaction transaction(database);
  for (const auto& [id, c] : cameras.cameras) {
    Camera camera = *database->ReadCamera(id);
    camera.model_id = c.model_id;
    camera.params = c.params;
    camera.prior_focal_length = true;
    database->UpdateCamera(camera);
  }
  transaction.Commit();
  return static_cast<int>(cameras.cameras.size());
}

void PointTriangulatorOptions::Check() const {
  HDDNET_CHECK(!database_path.empty(), "--database_path is required");
  HDDNET_CHECK(fs::is_regular_file(database_path), "database ", database_path, " does not exist");
  HDDNET_CHECK(!image_path.empty(), "--image_path is required");
  HDDNET_CHECK(!reference_path.empty(), "--reference_path is required");
  HDDNET_CHECK(!output_path.empty(), "--output_path is required");
  HDDNET_CHECK(!fs::exists(fs::path(output_path) / "points3D.bin") &&
                   !fs::exists(fs::path(output_path) / "points3D.txt"),
               "output folder ", output_path, " already holds a model: choose another folder");
}

PointTriangulatorResult TriangulateReferenceModel(const PointTriangulatorOptions& options) {
  options.Check();
  const std::string exe = ColmapExecutable(options.colmap_executable);
  const fs::path out(options.output_path);
  fs::create_directories(out);
  const std::vector<ReferenceImage> references =
      ReadReferenceImages(options.reference_path, options.intrinsics_path);
  Reconstruction empty;
  {
    const std::unique_ptr<Database> database = Database::Open(options.database_path);
    empty = BuildEmptyReferenceModel(*database, references, {});
  }
  const fs::path empty_path = out / "empty";
  WriteColmapTextModel(empty, empty_path.string());

  std::vector<std::string> args = {"point_triangulator",
                                   "--database_path", options.database_path,
                                   "--image_path", options.image_path,
                                   "--input_path", empty_path.string(),
                                   "--output_path", out.string(),
                                   "--Mapper.ba_refine_focal_length", "0",
                                   "--Mapper.ba_refine_principal_point", "0",
                                   "--Mapper.ba_refine_extra_params", "0"};
  args.insert(args.end(), options.extra_args.begin(), options.extra_args.end());
  RunColmap(exe, args, (out / "point_triangulator.log").string());

  PointTriangulatorResult result;
  result.model_path = out.string();
  result.num_reference_images = static_cast<int>(references.size());
  result.statistics = AnalyzeModel(exe, out.string(), (out / "model_analyzer.log").string());
  return result;
}

}  // namespace hddnet
