#include "generate_scene_command.h"

#include <exception>
#include <iostream>
#include <string>

#include <boost/program_options.hpp>

#include "synth/homography_sequence.h"
#include "synth/scene.h"
#include "util/error.h"
#include "util/misc.h"
#include "util/timer.h"

namespace hddnet {

int RunGenerateScene(int argc, char** argv) {
  namespace po = boost::program_options;
  std::string output_path, type = "scene", constant_images, unrelated_images;
  int num_images = 0, width = 640, height = 480;
  unsigned int seed = 7;
  double focal = 0;
  po::options_description desc(
      "hddnet_colmap generate_scene: synthetic images with exact ground truth\n"
      "  scene:      OUTPUT/images/*.jpg, OUTPUT/cameras.txt (NAME fx fy cx cy R t per line,\n"
      "              COLMAP pixel convention) and OUTPUT/sparse_gt/ (COLMAP text model)\n"
      "  homography: OUTPUT/1.ppm .. N.ppm and OUTPUT/H_1_k (HPatches layout)\n"
      "Options");
  desc.add_options()
      ("help,h", "print this help")
      ("output_path", po::value<std::string>(&output_path), "output folder (required)")
      ("type", po::value<std::string>(&type)->default_value(type), "scene | homography")
      ("num_images", po::value<int>(&num_images),
       "number of images (default 8 for scene, 6 for homography)")
      ("width", po::value<int>(&width)->default_value(width), "image width")
      ("height", po::value<int>(&height)->default_value(height), "image height")
      ("seed", po::value<unsigned int>(&seed)->default_value(seed), "random seed")
      ("focal", po::value<double>(&focal),
       "scene: focal length in pixels (default 0.875 * width, a 60 degree field of view)")
      ("constant_images", po::value<std::string>(&constant_images),
       "scene: views (0-based, comma-separated) rendered as one constant grey: no keypoints")
      ("unrelated_images", po::value<std::string>(&unrelated_images),
       "scene: views (0-based, comma-separated) replaced by the same camera's view of another "
       "scene each: they match nothing (partial data for the pipelines' tests)");
  try {
    po::variables_map vm;
    po::store(po::command_line_parser(argc, argv).options(desc).run(), vm);
    if (vm.count("help")) {
      std::cout << desc << std::endl;
      return 0;
    }
    po::notify(vm);
    HDDNET_CHECK(!output_path.empty(), "generate_scene: --output_path is required");
    Timer timer;
    if (type == "scene") {
      synth::SceneOptions options;
      options.num_images = vm.count("num_images") ? num_images : 8;
      options.width = width;
      options.height = height;
      options.seed = seed;
      options.focal = vm.count("focal") ? focal : 0.875 * width;
      if (!constant_images.empty())
        options.constant_views = ParseIntList(constant_images, "--constant_images");
      if (!unrelated_images.empty())
        options.unrelated_views = ParseIntList(unrelated_images, "--unrelated_images");
      const std::vector<synth::SceneView> views = synth::RenderScene(options);
      synth::WriteScene(views, output_path);
      std::cout << "Wrote " << views.size() << " images of " << width << "x" << height << " to "
                << output_path << "/images, ground-truth cameras to " << output_path
                << "/cameras.txt and a COLMAP model to " << output_path << "/sparse_gt ("
                << FormatDuration(timer.ElapsedSeconds()) << ")" << std::endl;
    } else if (type == "homography") {
      const int n = vm.count("num_images") ? num_images : 6;
      HDDNET_CHECK(vm.count("focal") + vm.count("constant_images") + vm.count("unrelated_images") == 0,
                   "generate_scene: --focal, --constant_images and --unrelated_images apply to "
                   "--type scene only");
      synth::WriteHomographySequence(output_path, width, height, seed, n);
      std::cout << "Wrote " << n << " images of " << width << "x" << height << " (1.ppm .. " << n
                << ".ppm) and " << n - 1 << " homographies (H_1_k) to " << output_path << " ("
                << FormatDuration(timer.ElapsedSeconds()) << ")" << std::endl;
    } else {
      throw Error(Msg("generate_scene: --type must be 'scene' or 'homography', got '", type, "'"));
    }
  } catch (const po::error& e) {
    std::cerr << "generate_scene: " << e.what() << "\n" << desc << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}

}  // namespace hddnet
