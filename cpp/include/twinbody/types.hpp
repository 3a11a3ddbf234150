// Common numeric types of the core.
#pragma once
#include <Eigen/Dense>

namespace twinbody {

using Vec = Eigen::VectorXd;
using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat2 = Eigen::Matrix2d;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Largest number of rows one joint contributes, and largest velocity dimension of one body.
constexpr int kMaxJointRows = 6;
constexpr int kMaxBodyDofs = 6;
// A joint's constraint Jacobian block with respect to one body: rows x (velocity dofs of the body).
// Fixed maximum size: lives on the stack / inside Data, never on the heap.
using JointBlock = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, kMaxJointRows, kMaxBodyDofs>;

constexpr int kGround = -1;

}  // namespace twinbody
