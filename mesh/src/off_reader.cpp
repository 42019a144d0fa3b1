// cleave's own reader for Object File Format (.off) files, including the off-standard headers real
// corpora use: COFF/NOFF/CNOFF/STOFF/4OFF/nOFF, counts on the header line, '#' comments, per-vertex
// and per-face colours, polygons, and blank lines anywhere.
#include "polygon.hpp"

#include <cleave/mesh/io.hpp>

#include <charconv>
#include <cmath>
#include <istream>
#include <iterator>
#include <sstream>
#include <string_view>

namespace cleave::mesh {

namespace {

// Walks the file line by line, skipping comments and blank lines, and splits lines into tokens.
class OffLexer {
public:
  explicit OffLexer(std::string text) : text_(std::move(text)) {}

  // Next non-empty line with comments removed; false at the end of the file.
  bool nextLine(std::string_view& line) {
    while (pos_ < text_.size()) {
      std::size_t end = text_.find('\n', pos_);
      if (end == std::string::npos) end = text_.size();
      std::string_view l(text_.data() + pos_, end - pos_);
      pos_ = end + 1;
      ++line_number_;
      if (auto hash = l.find('#'); hash != std::string_view::npos) l = l.substr(0, hash);
      if (l.find_first_not_of(" \t\r\f\v") == std::string_view::npos) continue;
      line = l;
      return true;
    }
    return false;
  }
  std::size_t lineNumber() const { return line_number_; }
  std::size_t bytesLeft() const { return pos_ < text_.size() ? text_.size() - pos_ : 0; }

private:
  std::string text_;
  std::size_t pos_ = 0;
  std::size_t line_number_ = 0;
};

// Splits a line into whitespace-separated tokens.
std::vector<std::string_view> tokens(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    std::size_t j = i;
    while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

bool parseDouble(std::string_view s, double& x) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), x);
  return ec == std::errc() && p == s.data() + s.size();
}

bool parseCount(std::string_view s, std::uint64_t& n) {
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), n);
  return ec == std::errc() && p == s.data() + s.size();
}

bool parseIndex(std::string_view s, std::int64_t& n) {
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), n);
  return ec == std::errc() && p == s.data() + s.size();
}

struct OffHeader {
  bool homogeneous = false; // 4OFF: x y z w
  int dimension = 3;        // nOFF: dimension given after the keyword
};

// Recognises [ST][C][N][4][n]OFF and returns the flags, or false when `keyword` is not an OFF header.
bool parseKeyword(std::string_view keyword, OffHeader& h) {
  if (keyword.size() < 3 || keyword.substr(keyword.size() - 3) != "OFF") return false;
  std::string_view prefix = keyword.substr(0, keyword.size() - 3);
  if (prefix.starts_with("ST")) prefix.remove_prefix(2);
  if (prefix.starts_with("C")) prefix.remove_prefix(1);
  if (prefix.starts_with("N")) prefix.remove_prefix(1);
  if (prefix.starts_with("4")) {
    h.homogeneous = true;
    prefix.remove_prefix(1);
  }
  if (prefix.starts_with("n")) {
    h.dimension = -1; // read from the file
    prefix.remove_prefix(1);
  }
  return prefix.empty();
}

} // namespace

Result<LoadedMesh> readOff(std::istream& in, const std::string& name, const LoadOptions& options) {
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return {ErrorCode::IoError, name + ": read error"};
  OffLexer lex(std::move(text));
  auto fail = [&](const std::string& what) {
    return Result<LoadedMesh>(ErrorCode::ParseError, name + ": line " + std::to_string(lex.lineNumber()) + ": " + what);
  };

  std::string_view line;
  if (!lex.nextLine(line)) return {ErrorCode::EmptyMesh, name + ": empty file"};
  std::vector<std::string_view> tok = tokens(line);
  OffHeader header;
  std::vector<std::string_view> numbers; // tokens after the keyword, possibly on following lines
  if (parseKeyword(tok[0], header)) {
    if (tok.size() > 1 && tok[1] == "BINARY") return fail("binary OFF is not supported");
    numbers.assign(tok.begin() + 1, tok.end());
  } else {
    numbers = tok; // headerless OFF: the counts come first (allowed by the format)
  }
  auto need = [&](std::size_t count) {
    while (numbers.size() < count) {
      if (!lex.nextLine(line)) return false;
      auto more = tokens(line);
      numbers.insert(numbers.end(), more.begin(), more.end());
    }
    return true;
  };
  std::size_t next = 0;
  if (header.dimension < 0) {
    std::uint64_t dim = 0;
    if (!need(1) || !parseCount(numbers[0], dim)) return fail("nOFF header without a dimension");
    if (dim != 3) return fail("only 3-dimensional nOFF is supported, this file has dimension " + std::to_string(dim));
    header.dimension = 3;
    next = 1;
  }
  std::uint64_t nv = 0, nf = 0;
  if (!need(next + 2) || !parseCount(numbers[next], nv) || !parseCount(numbers[next + 1], nf))
    return fail("expected vertex and face counts");
  // The edge count (third number) is optional in practice and ignored. Counts on the header line are
  // followed by nothing else; anything after them belongs to no vertex.

  // A vertex needs at least 6 bytes ("0 0 0\n") and a face at least 8: refuse counts the file cannot hold
  // before reserving memory for them.
  const std::size_t bytes = lex.bytesLeft();
  if (nv > bytes / 6 + 1 || nf > bytes / 8 + 1)
    return fail("header claims " + std::to_string(nv) + " vertices and " + std::to_string(nf) +
                " faces, more than the " + std::to_string(bytes) + " remaining bytes can hold");
  if (nf > options.max_triangles) return fail("too many faces: " + std::to_string(nf));

  LoadedMesh out;
  out.report.reader = "cleave-off";
  out.report.format = "off";
  TriangleMesh& mesh = out.mesh;
  mesh.vertices.reserve(nv);
  const std::size_t coords = header.homogeneous ? 4 : 3;
  for (std::uint64_t i = 0; i < nv; ++i) {
    if (!lex.nextLine(line))
      return {ErrorCode::ParseError,
              name + ": truncated: expected " + std::to_string(nv) + " vertices, found " + std::to_string(i)};
    tok = tokens(line);
    if (tok.size() < coords)
      return fail("vertex " + std::to_string(i) + " has fewer than " + std::to_string(coords) + " coordinates");
    double x[4] = {0, 0, 0, 1};
    for (std::size_t c = 0; c < coords; ++c)
      if (!parseDouble(tok[c], x[c]))
        return fail("vertex " + std::to_string(i) + ": not a number: '" + std::string(tok[c]) + "'");
    if (header.homogeneous) {
      if (x[3] == 0) return {ErrorCode::NonFiniteInput, name + ": vertex " + std::to_string(i) + " has w = 0"};
      for (int c = 0; c < 3; ++c) x[c] /= x[3];
    }
    Vec3 p(x[0], x[1], x[2]);
    if (!p.allFinite())
      return {ErrorCode::NonFiniteInput, name + ": vertex " + std::to_string(i) + " has a non-finite coordinate"};
    mesh.vertices.push_back(p);
  }

  std::vector<Vec3> corners;
  std::vector<std::uint32_t> ids;
  std::vector<std::array<std::uint32_t, 3>> tris;
  for (std::uint64_t f = 0; f < nf; ++f) {
    if (!lex.nextLine(line))
      return {ErrorCode::ParseError,
              name + ": truncated: expected " + std::to_string(nf) + " faces, found " + std::to_string(f)};
    tok = tokens(line);
    std::uint64_t n = 0;
    if (!parseCount(tok[0], n))
      return fail("face " + std::to_string(f) + ": bad corner count '" + std::string(tok[0]) + "'");
    if (tok.size() < n + 1)
      return fail("face " + std::to_string(f) + " lists fewer than its " + std::to_string(n) + " corners");
    ++out.report.faces_read;
    if (n < 3) {
      ++out.report.non_surface_faces_skipped;
      continue;
    }
    ids.clear();
    corners.clear();
    for (std::uint64_t k = 0; k < n; ++k) {
      std::int64_t idx = 0;
      if (!parseIndex(tok[k + 1], idx))
        return fail("face " + std::to_string(f) + ": bad index '" + std::string(tok[k + 1]) + "'");
      if (idx < 0 || static_cast<std::uint64_t>(idx) >= nv)
        return fail("face " + std::to_string(f) + " refers to vertex " + std::to_string(idx) + ", but there are " +
                    std::to_string(nv));
      ids.push_back(static_cast<std::uint32_t>(idx));
      corners.push_back(mesh.vertices[static_cast<std::size_t>(idx)]);
    }
    tris.clear();
    detail::triangulatePolygon(corners, tris);
    if (n > 3) ++out.report.polygons_triangulated;
    for (const auto& t : tris) {
      mesh.triangles.push_back({ids[t[0]], ids[t[1]], ids[t[2]]});
      mesh.source.push_back(static_cast<std::uint32_t>(f));
    }
    if (mesh.triangles.size() > options.max_triangles) return fail("too many triangles");
  }
  if (mesh.triangles.empty()) return {ErrorCode::EmptyMesh, name + ": no triangles (" + std::to_string(nf) + " faces)"};
  if (lex.nextLine(line))
    out.report.notes.push_back("ignored text after the last face (line " + std::to_string(lex.lineNumber()) + ")");
  if (out.report.non_surface_faces_skipped > 0)
    out.report.notes.push_back(std::to_string(out.report.non_surface_faces_skipped) +
                               " faces with fewer than 3 corners dropped; the others are kept");
  if (options.merge_exact_duplicates) out.report.exact_duplicates_merged = detail::mergeExactDuplicates(mesh);
  out.report.parts.push_back({name, 0, static_cast<std::uint32_t>(mesh.triangles.size()), "", 0, ""});
  return out;
}

} // namespace cleave::mesh
