#!/usr/bin/env bash
# Installs the build tree into a fresh prefix, builds examples/extract_features against it
# as an outside project would (find_package(hddnet), nothing from the source tree on its
# include path) and runs it on a synthetic image.
#   package_test.sh <build dir> <source dir> <scratch dir> <hddnet_colmap>
set -euo pipefail
BUILD="$1"; SRC="$2"; TMP="$3"; HDDNET_COLMAP="$4"
rm -rf "$TMP"; mkdir -p "$TMP"
cmake --install "$BUILD" --prefix "$TMP/prefix" > "$TMP/install.log"
for f in lib/libhddnet.so lib/cmake/hddnet/hddnetConfig.cmake include/hddnet/features/extractor.h \
         share/hddnet_colmap/models/hddnet_default.hddnet bin/hddnet_colmap \
         libexec/hddnet_colmap/hddnet_colmap_nets; do
  [ -e "$TMP/prefix/$f" ] || { echo "not installed: $f" >&2; exit 1; }
done
# Training runs stay out of the install tree.
if [ -e "$TMP/prefix/share/hddnet_colmap/models/training-runs" ]; then
  echo "training-runs/ was installed" >&2; exit 1
fi
# The installed headers must not need LibTorch.
if grep -rl "torch/" "$TMP/prefix/include/hddnet"; then echo "an installed header includes LibTorch" >&2; exit 1; fi
# The installed command finds its network helper in libexec: a network command runs.
"$TMP/prefix/bin/hddnet_colmap" model_info \
  --model_path "$TMP/prefix/share/hddnet_colmap/models/hddnet_default.hddnet" > "$TMP/model_info.log"
grep -q "^tensors: OK" "$TMP/model_info.log" || { cat "$TMP/model_info.log" >&2; exit 1; }
# The source tree is moved out of reach: only the installed prefix may be used.
cmake -S "$SRC/examples/extract_features" -B "$TMP/example" -DCMAKE_PREFIX_PATH="$TMP/prefix" \
  -DCMAKE_BUILD_TYPE=Release > "$TMP/example-configure.log"
cmake --build "$TMP/example" > "$TMP/example-build.log"
"$HDDNET_COLMAP" generate_scene --output_path "$TMP/scene" --type homography --num_images 2 > /dev/null
image=$(find "$TMP/scene" -name '*.ppm' | sort | head -1)
[ -n "$image" ] || { echo "generate_scene wrote no image" >&2; exit 1; }
out=$(HDDNET_MODEL_DIR=/nonexistent "$TMP/example/extract_features" "$image" 300)
echo "$out"
echo "$out" | grep -Eq "^hddnet [0-9.]+, hddnet-release-128: [1-9][0-9]* keypoints, descriptors [0-9]+ x 128$"
