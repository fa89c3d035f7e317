#pragma once
// `hddnet_colmap generate_scene`: writes a synthetic multi-view scene (images + ground-truth
// cameras) or an HPatches-style homography sequence, for demos and tests without datasets.
namespace hddnet {

// --output_path DIR (required), --type scene|homography, --num_images, --width, --height,
// --seed, --focal (scene only). Returns 0 on success, non-zero with a message on error.
int RunGenerateScene(int argc, char** argv);

}  // namespace hddnet
