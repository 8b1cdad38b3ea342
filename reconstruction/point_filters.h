#pragma once
// Point-cloud filters of depth fusion (depth_fusion.h), on plain Eigen
// points: a voxel grid and statistical outlier removal. They replace PCL's
// VoxelGrid and StatisticalOutlierRemoval, which sorted every point and ran
// a k-d tree search per point (together about half of depth fusion's time);
// the rules are the same, so the results differ from PCL's only by
// floating-point rounding (PCL computes in float) and the output order.

#include <vector>

#include <Eigen/Core>

namespace seereach {

// Centroids of the points in each cubic voxel of edge `voxel_size_m`
// (voxel = floor(coordinate / edge) per axis), the voxels in the order they
// are first met, so the output is as deterministic as the input order.
// `voxel_of`, when given, receives each point's voxel index.
std::vector<Eigen::Vector3d> VoxelCentroids(const std::vector<Eigen::Vector3d>& points, double voxel_size_m,
                                            std::vector<int>* voxel_of = nullptr);

// Mean Euclidean distance of every point to its k nearest other points
// (exact, ties aside). The search runs on a hash grid of cubic cells, the
// candidates gathered once per cell from its 3x3x3 block; a point whose k-th
// neighbour might lie outside the block (farther than the block's border)
// widens its own search shell by shell, and falls back to all points when a
// shell would hold more cells than there are occupied ones. `cell_size_m`
// sets the cost, not the answer (a few times the point spacing is best).
// Requires more than k points.
// On a CPU with AVX-512 the distance pass and, for k <= 16, the choice of
// the k nearest take 16-lane kernels, with the same bits as the portable
// code.
std::vector<double> MeanNeighbourDistances(const std::vector<Eigen::Vector3d>& points, int k, double cell_size_m);

// Whether MeanNeighbourDistances may take its AVX-512 kernels where the CPU
// has them (default true); tests switch them off to check the portable
// path on the same machine. Not meant to change during a search.
void AllowAvx512NeighbourSearch(bool allowed);

// PCL's StatisticalOutlierRemoval rule: a point is kept when its mean
// distance to its k nearest neighbours is at most mean + stddev_mult x sd of
// those distances over all points (sample standard deviation). Returns one
// flag per point (1 = kept).
std::vector<char> StatisticalInliers(const std::vector<Eigen::Vector3d>& points, int k, double stddev_mult,
                                     double cell_size_m);

}  // namespace seereach
