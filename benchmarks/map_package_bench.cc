// Google Benchmark: writing and opening (with full validation: integrity check, checksums, references) a map
// package of 200 prior images with 5000 SIFT keypoints each (1 million keypoints, 2/3 with 3D points).
// Run: build/benchmarks/map_package_bench --benchmark_min_time=1
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "formats/map_package/map_package_io.h"
#include "localization/retrieval/descriptor_index.h"

namespace geoloc {
namespace {

MapPackage BigMap(int images, int keypoints_per_image) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 1000);
  MapPackage m;
  m.georeference = Georeference(Crs::Utm(31, true), Sim3d(1.0, Eigen::Quaterniond::Identity(), Eigen::Vector3d(593000, 5763000, 0)));
  for (int i = 0; i < images; ++i) {
    PriorImage im;
    im.id = i;
    im.name = "img" + std::to_string(i) + ".jpg";
    im.camera = Camera::Create(CameraModelId::kPinhole, 1000, 1280, 720);
    im.cam_from_map = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(i, 0, 1.6));
    m.images.push_back(im);
    ImageKeypoints k;
    k.image_id = i;
    k.keypoints.resize(static_cast<size_t>(keypoints_per_image));
    k.descriptors.resize(static_cast<size_t>(keypoints_per_image) * 128);
    k.points.resize(static_cast<size_t>(keypoints_per_image));
    for (int j = 0; j < keypoints_per_image; ++j) {
      k.keypoints[static_cast<size_t>(j)] = Eigen::Vector4f(u(rng), u(rng), 2.0f, 0.5f);
      k.points[static_cast<size_t>(j)] = j % 3 ? Eigen::Vector3d(u(rng), u(rng), u(rng) * 0.02) : Eigen::Vector3d::Constant(NAN);
    }
    for (auto& d : k.descriptors) d = static_cast<std::uint8_t>(rng() & 0xFF);
    m.keypoints.push_back(std::move(k));
  }
  return m;
}

const std::string& BenchPath() {
  static const std::string path = (std::filesystem::temp_directory_path() / "geoloc_bench_map.gpkg").string();
  return path;
}

void BM_WriteMapPackage(benchmark::State& state) {
  MapPackage m = BigMap(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  for (auto _ : state) WriteMapPackage(BenchPath(), &m);
  state.counters["keypoints"] = static_cast<double>(state.range(0) * state.range(1));
}
BENCHMARK(BM_WriteMapPackage)->Args({200, 5000})->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_ReadMapPackage(benchmark::State& state) {
  MapPackage m = BigMap(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  WriteMapPackage(BenchPath(), &m);
  for (auto _ : state) {
    const MapPackage r = ReadMapPackage(BenchPath());
    benchmark::DoNotOptimize(r.keypoints.size());
  }
  state.counters["keypoints"] = static_cast<double>(state.range(0) * state.range(1));
  state.counters["file_MB"] = static_cast<double>(std::filesystem::file_size(BenchPath())) / 1e6;
}
BENCHMARK(BM_ReadMapPackage)->Args({200, 5000})->Args({20, 5000})->Unit(benchmark::kMillisecond);

// The issue-5 target: open the package (full validation) and build the descriptor index of its keypoints with 3D
// points, end to end.
void BM_OpenAndIndex(benchmark::State& state) {
  MapPackage m = BigMap(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  WriteMapPackage(BenchPath(), &m);
  DescriptorIndexOptions o;
  o.num_trees = static_cast<int>(state.range(2));
  size_t indexed = 0;
  for (auto _ : state) {
    const MapPackage r = ReadMapPackage(BenchPath());
    const DescriptorIndex index(r.keypoints, o);
    indexed = index.size();
    benchmark::DoNotOptimize(indexed);
  }
  state.counters["indexed"] = static_cast<double>(indexed);
}
BENCHMARK(BM_OpenAndIndex)->Args({200, 5000, 4})->Args({200, 5000, 1})->Unit(benchmark::kMillisecond)->Iterations(2);

// The same with the index stored in the package (geoloc-map add-images / geoloc-map index): open with full
// validation (including the index's checksum), then read the trees instead of building them.
void BM_OpenAndStoredIndex(benchmark::State& state) {
  MapPackage m = BigMap(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  DescriptorIndexOptions o;
  o.num_trees = static_cast<int>(state.range(2));
  {
    const DescriptorIndex built(m.keypoints, o);
    StoredDescriptorIndex stored = built.Serialize();
    stored.keypoints_sha256 = KeypointsLayerChecksum(m);
    m.descriptor_index = std::move(stored);
  }
  WriteMapPackage(BenchPath(), &m);
  size_t indexed = 0;
  bool loaded = false;
  for (auto _ : state) {
    const MapPackage r = ReadMapPackage(BenchPath());
    const DescriptorIndex index(r.keypoints, o, r.descriptor_index ? &*r.descriptor_index : nullptr);
    indexed = index.size();
    loaded = index.loaded_from_storage();
    benchmark::DoNotOptimize(indexed);
  }
  if (!loaded) state.SkipWithError("the stored index was not used");
  state.counters["indexed"] = static_cast<double>(indexed);
  state.counters["stored_MB"] = static_cast<double>(m.descriptor_index->data.size()) / 1e6;
}
BENCHMARK(BM_OpenAndStoredIndex)->Args({200, 5000, 4})->Args({200, 5000, 1})->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace
}  // namespace geoloc

BENCHMARK_MAIN();
