#include "geometry/absolute_pose.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "image/camera_models.h"
#include "util/error.h"

namespace hddnet {

void AbsolutePoseOptions::Check() const {
  HDDNET_CHECK(max_error > 0, "absolute pose option max_error must be > 0 pixels, got ",
               max_error);
  HDDNET_CHECK(confidence > 0 && confidence < 1,
               "absolute pose option confidence must be in (0, 1), got ", confidence);
  HDDNET_CHECK(max_num_trials > 0, "absolute pose option max_num_trials must be > 0, got ",
               max_num_trials);
  HDDNET_CHECK(min_num_trials >= 0 && min_num_trials <= max_num_trials,
               "absolute pose option min_num_trials must be in [0, max_num_trials = ",
               max_num_trials, "], got ", min_num_trials);
  HDDNET_CHECK(min_num_inliers >= 0, "absolute pose option min_num_inliers must be >= 0, got ",
               min_num_inliers);
  HDDNET_CHECK(min_inlier_ratio >= 0 && min_inlier_ratio <= 1,
               "absolute pose option min_inlier_ratio must be in [0, 1], got ", min_inlier_ratio);
  HDDNET_CHECK(loss == "cauchy" || loss == "huber" || loss == "trivial",
               "absolute pose option loss must be 'cauchy', 'huber' or 'trivial', got '", loss,
               "'");
  HDDNET_CHECK(loss_scale > 0, "absolute pose option loss_scale must be > 0 pixels, got ",
               loss_scale);
  HDDNET_CHECK(max_refinement_iterations >= 0,
               "absolute pose option max_refinement_iterations must be >= 0, got ",
               max_refinement_iterations);
}

namespace {

// ---------------------------------------------------------------------------------------
// P3P after Persson & Nordberg's Lambda Twist (ECCV 2018), written from the equations:
// the depths L = (l1, l2, l3) of the three points along their bearings satisfy
//   L^T M_ij L = a_ij,  M_ij the quadratic form l_i^2 + l_j^2 - 2 b_ij l_i l_j,
// with b_ij = y_i . y_j and a_ij = |X_i - X_j|^2. Eliminating the a's gives two
// homogeneous conics D1 = a23 M12 - a12 M23 and D2 = a23 M13 - a13 M23 whose (at most
// four) common points are the solutions. A degenerate member D0 of their pencil (a root
// of the cubic det(D1 + g D2) = 0) is a pair of lines; intersecting each line with D1 or
// D2 gives the directions of L, the scale comes from one a_ij, and Gauss-Newton on the
// three distance equations polishes the depths. The pose then follows from the three
// camera-frame points by a least-squares rotation (always orthonormal).

// Real roots of c3 x^3 + c2 x^2 + c1 x + c0 (degree drops when the leading terms vanish).
std::vector<double> RealPolynomialRoots(double c3, double c2, double c1, double c0) {
  const double cmax = std::max({std::abs(c3), std::abs(c2), std::abs(c1), std::abs(c0)});
  std::vector<double> roots;
  if (!(cmax > 0) || !std::isfinite(cmax)) return roots;
  c3 /= cmax, c2 /= cmax, c1 /= cmax, c0 /= cmax;
  constexpr double kTiny = 1e-14;
  if (std::abs(c3) < kTiny) {
    if (std::abs(c2) < kTiny) {
      if (std::abs(c1) >= kTiny) roots.push_back(-c0 / c1);
      return roots;
    }
    const double disc = c1 * c1 - 4 * c2 * c0;
    if (disc < 0) return roots;
    // Stable form: no cancellation between -c1 and the square root.
    const double q = -0.5 * (c1 + std::copysign(std::sqrt(disc), c1));
    if (q != 0) roots.push_back(c0 / q);
    roots.push_back(q / c2);
    return roots;
  }
  // Monic, then depressed: x = t - a / 3, t^3 + p t + q = 0.
  const double a = c2 / c3, b = c1 / c3, c = c0 / c3;
  const double p = b - a * a / 3, q = 2 * a * a * a / 27 - a * b / 3 + c;
  const double disc = q * q / 4 + p * p * p / 27;
  if (disc > 0) {
    const double A = -std::copysign(std::cbrt(std::abs(q) / 2 + std::sqrt(disc)), q);
    const double B = A != 0 ? -p / (3 * A) : 0;
    roots.push_back(A + B - a / 3);
  } else if (p == 0) {
    roots.push_back(-a / 3);
  } else {
    const double r = 2 * std::sqrt(-p / 3);
    const double arg = std::clamp(3 * q / (p * r), -1.0, 1.0);
    const double phi = std::acos(arg) / 3;
    for (int k = 0; k < 3; ++k) roots.push_back(r * std::cos(phi - 2 * M_PI * k / 3) - a / 3);
  }
  // Newton polish on the (normalised) cubic: the closed forms lose digits near double roots.
  for (double& x : roots) {
    for (int it = 0; it < 3; ++it) {
      const double f = ((c3 * x + c2) * x + c1) * x + c0;
      const double df = (3 * c3 * x + 2 * c2) * x + c1;
      if (df == 0) break;
      const double x_new = x - f / df;
      const double f_new = ((c3 * x_new + c2) * x_new + c1) * x_new + c0;
      if (!(std::abs(f_new) < std::abs(f))) break;
      x = x_new;
    }
  }
  return roots;
}

// Adjugate of a 3x3 matrix: its rows are the cross products of A's columns.
Eigen::Matrix3d Adjugate(const Eigen::Matrix3d& A) {
  Eigen::Matrix3d adj;
  adj.row(0) = A.col(1).cross(A.col(2)).transpose();
  adj.row(1) = A.col(2).cross(A.col(0)).transpose();
  adj.row(2) = A.col(0).cross(A.col(1)).transpose();
  return adj;
}

// The three distance equations F(L) = 0 (pairs 12, 13, 23) and their Jacobian.
struct DistanceEquations {
  double b12, b13, b23, a12, a13, a23;
  Eigen::Vector3d F(const Eigen::Vector3d& l) const {
    return {l(0) * l(0) + l(1) * l(1) - 2 * b12 * l(0) * l(1) - a12,
            l(0) * l(0) + l(2) * l(2) - 2 * b13 * l(0) * l(2) - a13,
            l(1) * l(1) + l(2) * l(2) - 2 * b23 * l(1) * l(2) - a23};
  }
  Eigen::Matrix3d J(const Eigen::Vector3d& l) const {
    Eigen::Matrix3d j;
    j << 2 * (l(0) - b12 * l(1)), 2 * (l(1) - b12 * l(0)), 0,  //
        2 * (l(0) - b13 * l(2)), 0, 2 * (l(2) - b13 * l(0)),   //
        0, 2 * (l(1) - b23 * l(2)), 2 * (l(2) - b23 * l(1));
    return j;
  }
  // Newton's method; keeps only steps that lower the residual.
  void Polish(Eigen::Vector3d* l) const {
    Eigen::Vector3d f = F(*l);
    for (int it = 0; it < 8; ++it) {
      const Eigen::Matrix3d j = J(*l);
      const Eigen::FullPivLU<Eigen::Matrix3d> lu(j);
      if (!lu.isInvertible()) return;
      const Eigen::Vector3d next = *l - lu.solve(f);
      const Eigen::Vector3d f_next = F(next);
      if (!next.allFinite() || !(f_next.squaredNorm() < f.squaredNorm())) return;
      *l = next;
      f = f_next;
      if (f.lpNorm<Eigen::Infinity>() < 1e-15) return;
    }
  }
};

// Least-squares rotation and translation with cam_i = R * world_i + t (Kabsch); for three
// points of congruent triangles it is exact.
CameraPose AlignPoints(const std::array<Eigen::Vector3d, 3>& world,
                       const std::array<Eigen::Vector3d, 3>& cam) {
  const Eigen::Vector3d mw = (world[0] + world[1] + world[2]) / 3;
  const Eigen::Vector3d mc = (cam[0] + cam[1] + cam[2]) / 3;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i = 0; i < 3; ++i) cov += (cam[i] - mc) * (world[i] - mw).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) S(2, 2) = -1;
  CameraPose pose;
  pose.R = svd.matrixU() * S * svd.matrixV().transpose();
  pose.t = mc - pose.R * mw;
  return pose;
}

}  // namespace

std::vector<CameraPose> SolveP3P(const std::array<Eigen::Vector3d, 3>& bearings,
                                 const std::array<Eigen::Vector3d, 3>& points3D) {
  std::vector<CameraPose> poses;
  std::array<Eigen::Vector3d, 3> y;
  for (int i = 0; i < 3; ++i) {
    if (!bearings[i].allFinite() || !points3D[i].allFinite()) return poses;
    const double norm = bearings[i].norm();
    if (!(norm > 1e-12)) return poses;
    y[i] = bearings[i] / norm;
  }
  const std::array<Eigen::Vector3d, 3>& X = points3D;
  // Degenerate: (nearly) collinear world points leave the rotation about their line free;
  // (nearly) parallel bearings make two points one.
  const Eigen::Vector3d e1 = X[1] - X[0], e2 = X[2] - X[0];
  if (!(e1.cross(e2).norm() > 1e-10 * e1.norm() * e2.norm())) return poses;
  for (int i = 0; i < 3; ++i) {
    if (!(y[i].cross(y[(i + 1) % 3]).norm() > 1e-10)) return poses;
  }
  // Distances normalised by the largest so that the conics are well scaled; the depths are
  // scaled back at the end.
  double a12 = (X[0] - X[1]).squaredNorm(), a13 = (X[0] - X[2]).squaredNorm(),
         a23 = (X[1] - X[2]).squaredNorm();
  const double a_max = std::max({a12, a13, a23});
  a12 /= a_max, a13 /= a_max, a23 /= a_max;
  const double depth_scale = std::sqrt(a_max);
  const double b12 = y[0].dot(y[1]), b13 = y[0].dot(y[2]), b23 = y[1].dot(y[2]);
  const DistanceEquations eq{b12, b13, b23, a12, a13, a23};

  Eigen::Matrix3d M12, M13, M23;
  M12 << 1, -b12, 0, -b12, 1, 0, 0, 0, 0;
  M13 << 1, 0, -b13, 0, 0, 0, -b13, 0, 1;
  M23 << 0, 0, 0, 0, 1, -b23, 0, -b23, 1;
  const Eigen::Matrix3d D1 = a23 * M12 - a12 * M23, D2 = a23 * M13 - a13 * M23;

  // det(D1 + g D2) = det D1 + g tr(adj(D1) D2) + g^2 tr(adj(D2) D1) + g^3 det D2.
  const double c3 = D2.determinant(), c0 = D1.determinant();
  const double c1 = (Adjugate(D1) * D2).trace(), c2 = (Adjugate(D2) * D1).trace();
  // Degenerate members as (alpha, beta): D0 = alpha D1 + beta D2.
  std::vector<Eigen::Vector2d> members;
  for (const double g : RealPolynomialRoots(c3, c2, c1, c0)) {
    if (std::isfinite(g)) members.push_back(Eigen::Vector2d(1, g).normalized());
  }
  const double cmax = std::max({std::abs(c3), std::abs(c2), std::abs(c1), std::abs(c0)});
  if (std::abs(c3) < 1e-10 * cmax) members.emplace_back(0, 1);  // D2 itself (root at infinity)

  struct Candidate {
    Eigen::Vector3d depths;
    double residual;
  };
  std::vector<Candidate> candidates;
  for (const Eigen::Vector2d& m : members) {
    Eigen::Matrix3d D0 = m(0) * D1 + m(1) * D2;
    const double norm = D0.norm();
    if (!(norm > 0)) continue;
    D0 /= norm;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(D0);
    if (eig.info() != Eigen::Success) continue;
    const Eigen::Vector3d ev = eig.eigenvalues();  // ascending
    // A pair of real lines needs eigenvalues of opposite signs around the null one; same
    // signs mean two complex lines through one real point: no real solution from it.
    if (!(ev(0) < 0 && ev(2) > 0 && std::abs(ev(1)) < std::min(-ev(0), ev(2)))) continue;
    const Eigen::Vector3d v_neg = eig.eigenvectors().col(0), v_pos = eig.eigenvectors().col(2);
    // On the lines alpha D1 = -beta D2; intersect with the member of larger weight in the
    // pencil complement (the other may vanish there).
    const Eigen::Matrix3d& C = std::abs(m(0)) >= std::abs(m(1)) ? D2 : D1;
    for (const double sign : {1.0, -1.0}) {
      // ev2 (v_pos . L)^2 + ev0 (v_neg . L)^2 = 0  <=>  n . L = 0 for the two normals n.
      const Eigen::Vector3d n =
          (std::sqrt(ev(2)) * v_pos + sign * std::sqrt(-ev(0)) * v_neg).normalized();
      const Eigen::Vector3d p = n.unitOrthogonal(), q = n.cross(p).normalized();
      // L = s p + t q on the line; C restricted: A s^2 + 2 B s t + E t^2 = 0.
      const double A = p.dot(C * p), B = p.dot(C * q), E = q.dot(C * q);
      double disc = B * B - A * E;
      const double tol = 1e-12 * (B * B + std::abs(A * E));
      if (disc < -tol) continue;
      disc = std::max(disc, 0.0);
      std::vector<Eigen::Vector3d> dirs;
      const bool s_free = std::abs(A) >= std::abs(E);  // solve for s with t = 1, or vice versa
      const double lead = s_free ? A : E, trail = s_free ? E : A;
      if (!(std::abs(lead) > 1e-14)) continue;  // the whole line lies on C: degenerate
      const double qq = -(B + std::copysign(std::sqrt(disc), B));
      std::vector<double> ratios{qq / lead};
      if (qq != 0) ratios.push_back(trail / qq);
      for (const double r : ratios) dirs.push_back(s_free ? Eigen::Vector3d(r * p + q)
                                                          : Eigen::Vector3d(p + r * q));
      for (Eigen::Vector3d L : dirs) {
        L.normalize();
        if (L.sum() < 0) L = -L;
        // Scale from the best-conditioned distance equation (largest quadratic form).
        const double f12 = L.dot(M12 * L), f13 = L.dot(M13 * L), f23 = L.dot(M23 * L);
        double scale2;
        if (f12 >= f13 && f12 >= f23) scale2 = a12 / f12;
        else if (f13 >= f23) scale2 = a13 / f13;
        else scale2 = a23 / f23;
        if (!(scale2 > 0) || !std::isfinite(scale2)) continue;
        Eigen::Vector3d depths = std::sqrt(scale2) * L;
        eq.Polish(&depths);
        const double residual = eq.F(depths).lpNorm<Eigen::Infinity>();
        if (!depths.allFinite() || !(depths.minCoeff() > 1e-12) || !(residual < 1e-6)) continue;
        candidates.push_back({depths, residual});
      }
    }
  }
  // Each degenerate member yields the same solutions: keep one of each.
  std::sort(candidates.begin(), candidates.end(),
            [](const Candidate& a, const Candidate& b) { return a.residual < b.residual; });
  std::vector<Eigen::Vector3d> unique;
  for (const Candidate& c : candidates) {
    bool duplicate = false;
    for (const Eigen::Vector3d& u : unique) {
      if ((u - c.depths).lpNorm<Eigen::Infinity>() < 1e-7 * u.maxCoeff()) duplicate = true;
    }
    if (!duplicate && unique.size() < 4) unique.push_back(c.depths);
  }
  for (const Eigen::Vector3d& depths : unique) {
    std::array<Eigen::Vector3d, 3> cam;
    for (int i = 0; i < 3; ++i) cam[i] = depth_scale * depths(i) * y[i];
    const CameraPose pose = AlignPoints(X, cam);
    if (pose.R.allFinite() && pose.t.allFinite()) poses.push_back(pose);
  }
  return poses;
}

namespace {

// Squared reprojection error, +inf behind the camera; unchecked (the callers check the
// camera once).
double SquaredReprojectionError(int model_id, const double* params, const CameraPose& pose,
                                const Eigen::Vector2d& point2D, const Eigen::Vector3d& point3D) {
  const Eigen::Vector3d p = pose.R * point3D + pose.t;
  if (!(p.z() > std::numeric_limits<double>::epsilon())) {
    return std::numeric_limits<double>::infinity();
  }
  double x, y;
  CameraModelWorldToImage(model_id, params, p.x() / p.z(), p.y() / p.z(), &x, &y);
  const double dx = x - point2D.x(), dy = y - point2D.y();
  return dx * dx + dy * dy;
}

// RANSAC support: more inliers, then a lower sum of squared inlier errors.
struct Support {
  int num_inliers = 0;
  double sum_squared_error = std::numeric_limits<double>::infinity();
  bool BetterThan(const Support& o) const {
    return num_inliers > o.num_inliers ||
           (num_inliers == o.num_inliers && sum_squared_error < o.sum_squared_error);
  }
};

Support Score(int model_id, const std::vector<double>& params, const CameraPose& pose,
              const std::vector<Eigen::Vector2d>& points2D,
              const std::vector<Eigen::Vector3d>& points3D, double max_error,
              std::vector<char>* mask) {
  const double max_sq = max_error * max_error;
  Support s;
  s.sum_squared_error = 0;
  if (mask) mask->assign(points2D.size(), 0);
  for (size_t i = 0; i < points2D.size(); ++i) {
    const double e2 = SquaredReprojectionError(model_id, params.data(), pose, points2D[i], points3D[i]);
    if (e2 <= max_sq) {
      ++s.num_inliers;
      s.sum_squared_error += e2;
      if (mask) (*mask)[i] = 1;
    }
  }
  return s;
}

// Trials needed to draw an all-inlier sample of 3 with the given confidence.
int RequiredTrials(int num_inliers, size_t num_points, const AbsolutePoseOptions& o) {
  const double w = static_cast<double>(num_inliers) / num_points;
  const double p_good = w * w * w;
  if (p_good >= 1) return o.min_num_trials;
  if (p_good <= 0) return o.max_num_trials;
  const double k = std::log(1 - o.confidence) / std::log1p(-p_good);
  if (!(k < o.max_num_trials)) return o.max_num_trials;
  return std::max(o.min_num_trials, static_cast<int>(std::ceil(k)));
}

void CheckCorrespondences(const std::vector<Eigen::Vector2d>& points2D,
                          const std::vector<Eigen::Vector3d>& points3D) {
  HDDNET_CHECK(points2D.size() == points3D.size(), "absolute pose: ", points2D.size(),
               " 2D points but ", points3D.size(), " 3D points");
}

// Reprojection residual (pixels) of one correspondence; pose = angle-axis + translation.
struct ReprojectionCost {
  int model_id;
  int num_params;
  double params[16];
  double observed[2];
  double point[3];

  template <typename T>
  bool operator()(const T* angle_axis, const T* translation, T* residuals) const {
    const T X[3] = {T(point[0]), T(point[1]), T(point[2])};
    T p[3];
    ceres::AngleAxisRotatePoint(angle_axis, X, p);
    for (int i = 0; i < 3; ++i) p[i] += translation[i];
    T camera[16];
    for (int i = 0; i < num_params; ++i) camera[i] = T(params[i]);
    const T u = p[0] / p[2], v = p[1] / p[2];
    T x, y;
    CameraModelWorldToImage(model_id, camera, u, v, &x, &y);
    residuals[0] = x - T(observed[0]);
    residuals[1] = y - T(observed[1]);
    return true;
  }
};

}  // namespace

double ReprojectionError(int camera_model_id, const std::vector<double>& camera_params,
                         const CameraPose& pose, const Eigen::Vector2d& point2D,
                         const Eigen::Vector3d& point3D) {
  CheckCameraModelProjection(camera_model_id, camera_params);
  return std::sqrt(
      SquaredReprojectionError(camera_model_id, camera_params.data(), pose, point2D, point3D));
}

bool RefineAbsolutePose(int camera_model_id, const std::vector<double>& camera_params,
                        const std::vector<Eigen::Vector2d>& points2D,
                        const std::vector<Eigen::Vector3d>& points3D,
                        const std::vector<char>& inlier_mask, const AbsolutePoseOptions& options,
                        CameraPose* pose) {
  options.Check();
  CheckCameraModelProjection(camera_model_id, camera_params);
  CheckCorrespondences(points2D, points3D);
  HDDNET_CHECK(inlier_mask.size() == points2D.size(), "absolute pose refinement: inlier mask of ",
               inlier_mask.size(), " for ", points2D.size(), " correspondences");
  HDDNET_CHECK(pose != nullptr, "absolute pose refinement: no pose given");
  const int num_inliers = static_cast<int>(std::count_if(
      inlier_mask.begin(), inlier_mask.end(), [](char c) { return c != 0; }));
  if (num_inliers < 3 || !pose->R.allFinite() || !pose->t.allFinite()) return false;

  double angle_axis[3], translation[3] = {pose->t(0), pose->t(1), pose->t(2)};
  const Eigen::Matrix3d R = pose->R;  // Eigen is column-major
  ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(R.data()), angle_axis);

  std::unique_ptr<ceres::LossFunction> loss;
  if (options.loss == "cauchy") loss = std::make_unique<ceres::CauchyLoss>(options.loss_scale);
  if (options.loss == "huber") loss = std::make_unique<ceres::HuberLoss>(options.loss_scale);
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;  // one, shared
  ceres::Problem problem(problem_options);
  for (size_t i = 0; i < points2D.size(); ++i) {
    if (!inlier_mask[i]) continue;
    auto* cost = new ReprojectionCost{camera_model_id, static_cast<int>(camera_params.size()),
                                      {}, {points2D[i].x(), points2D[i].y()},
                                      {points3D[i].x(), points3D[i].y(), points3D[i].z()}};
    std::copy(camera_params.begin(), camera_params.end(), cost->params);
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 3, 3>(cost),
                             loss.get(), angle_axis, translation);
  }
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_refinement_iterations;
  solver_options.num_threads = 1;
  solver_options.minimizer_progress_to_stdout = false;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  if (!summary.IsSolutionUsable()) return false;
  Eigen::Matrix3d R_new;
  ceres::AngleAxisToRotationMatrix(angle_axis, ceres::ColumnMajorAdapter3x3(R_new.data()));
  const Eigen::Vector3d t_new(translation[0], translation[1], translation[2]);
  if (!R_new.allFinite() || !t_new.allFinite()) return false;
  pose->R = R_new;
  pose->t = t_new;
  return true;
}

AbsolutePoseResult EstimateAbsolutePose(int camera_model_id, const std::vector<double>& camera_params,
                                        const std::vector<Eigen::Vector2d>& points2D,
                                        const std::vector<Eigen::Vector3d>& points3D,
                                        const AbsolutePoseOptions& options) {
  options.Check();
  CheckCameraModelProjection(camera_model_id, camera_params);
  CheckCorrespondences(points2D, points3D);
  const size_t n = points2D.size();
  AbsolutePoseResult result;
  result.inlier_mask.assign(n, 0);
  if (n < 4) return result;

  std::vector<Eigen::Vector3d> bearings(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d uv = CameraModelImageToWorld(camera_model_id, camera_params, points2D[i]);
    bearings[i] = uv.homogeneous().normalized();
  }

  // Local optimisation: least squares (trivial loss) on the inliers of a new best, a few
  // iterations, repeated while the support grows.
  AbsolutePoseOptions lo_options = options;
  lo_options.loss = "trivial";
  lo_options.max_refinement_iterations = std::min(options.max_refinement_iterations, 10);
  constexpr int kMaxLocalSteps = 4;

  std::mt19937 rng(options.seed);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  Support best;
  best.num_inliers = -1;
  CameraPose best_pose;
  std::vector<char> best_mask(n, 0), mask;
  int required = options.max_num_trials;
  int trial = 0;
  for (; trial < options.max_num_trials && trial < required; ++trial) {
    size_t idx[3];
    idx[0] = pick(rng);
    do idx[1] = pick(rng); while (idx[1] == idx[0]);
    do idx[2] = pick(rng); while (idx[2] == idx[0] || idx[2] == idx[1]);
    const std::vector<CameraPose> poses =
        SolveP3P({bearings[idx[0]], bearings[idx[1]], bearings[idx[2]]},
                 {points3D[idx[0]], points3D[idx[1]], points3D[idx[2]]});
    bool improved = false;
    for (const CameraPose& pose : poses) {
      const Support s = Score(camera_model_id, camera_params, pose, points2D, points3D,
                              options.max_error, &mask);
      if (s.BetterThan(best)) {
        best = s;
        best_pose = pose;
        best_mask.swap(mask);
        improved = true;
      }
    }
    if (!improved) continue;
    if (options.local_optimization) {
      for (int step = 0; step < kMaxLocalSteps && best.num_inliers >= 6; ++step) {
        CameraPose pose = best_pose;
        if (!RefineAbsolutePose(camera_model_id, camera_params, points2D, points3D, best_mask,
                                lo_options, &pose)) {
          break;
        }
        const Support s = Score(camera_model_id, camera_params, pose, points2D, points3D,
                                options.max_error, &mask);
        if (!s.BetterThan(best)) break;
        best = s;
        best_pose = pose;
        best_mask.swap(mask);
      }
    }
    required = RequiredTrials(best.num_inliers, n, options);
  }
  result.num_trials = trial;
  if (best.num_inliers <= 0) return result;

  const auto accept = [&](int num_inliers) {
    return num_inliers >= 3 && num_inliers >= options.min_num_inliers &&
           num_inliers >= options.min_inlier_ratio * n;
  };
  result.pose = best_pose;
  result.inlier_mask = best_mask;
  result.num_inliers = best.num_inliers;
  result.success = accept(best.num_inliers);
  if (result.success && options.refine) {
    CameraPose pose = best_pose;
    if (RefineAbsolutePose(camera_model_id, camera_params, points2D, points3D, best_mask, options,
                           &pose)) {
      const Support s = Score(camera_model_id, camera_params, pose, points2D, points3D,
                              options.max_error, &result.inlier_mask);
      result.pose = pose;
      result.num_inliers = s.num_inliers;
      result.success = accept(s.num_inliers);
    }
  }
  // Mean error over the final inliers.
  double sum = 0;
  for (size_t i = 0; i < n; ++i) {
    if (result.inlier_mask[i]) {
      sum += std::sqrt(SquaredReprojectionError(camera_model_id, camera_params.data(), result.pose,
                                                points2D[i], points3D[i]));
    }
  }
  result.mean_inlier_error = result.num_inliers > 0 ? sum / result.num_inliers : 0;
  return result;
}

}  // namespace hddnet
