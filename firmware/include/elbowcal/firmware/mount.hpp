// Mount matrices: how a chip sits on the board. v_board = M · v_chip, the convention of Linux IIO's
// "mount-matrix" (Documentation/ABI/testing/sysfs-bus-iio, in_mount_matrix). M must be a rotation:
// orthonormal with determinant +1 (a determinant of -1 would mirror the field).
// Written in the config as a signed axis permutation ("y,-x,z": board x = chip y, board y = -chip x,
// board z = chip z) or as three rows of three numbers ([[0,1,0],[-1,0,0],[0,0,1]]).
#pragma once

#include <string>
#include <string_view>

#include "elbowcal/types.hpp"

namespace elbowcal::firmware {

/// "" when m is a rotation (orthonormal to 1e-3, determinant +1), else what is wrong with it.
std::string check_mount(const Mat3& m);
/// Parses "x,-y,z" style signed axes into m. "" on success, else the reason (m unchanged).
std::string parse_axes(std::string_view text, Mat3& m);
/// m as signed axes ("y,-x,z") if it is a signed permutation, else as three rows.
std::string format_mount(const Mat3& m);
/// The 24 rotations that are signed axis permutations (for the --check-mounting search).
const Mat3* signed_axis_rotations();
inline constexpr int kSignedAxisRotationCount = 24;

}  // namespace elbowcal::firmware
