// io/atomic_file.hpp's small helpers that the readers of every layout share: file_exists (regular files only) and
// read_text_lines (the split and id lists).
#include <doctest/doctest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <string>

#include <gatedrccb/io/atomic_file.hpp>

#include "gradcheck.hpp"

namespace io = gatedrccb::io;

TEST_CASE("file_exists: a regular file yes; a folder and a missing path no") {
  char tmpl[] = "/tmp/gatedrccb-textfiles-XXXXXX";
  REQUIRE(::mkdtemp(tmpl) != nullptr);
  const std::string dir = tmpl, file = dir + "/a.txt";
  io::write_file_atomic(file, std::string("x"), "test");
  CHECK(io::file_exists(file));
  CHECK_FALSE(io::file_exists(dir));  // fopen(dir, "rb") succeeds on Linux: a folder must not count as a file
  CHECK_FALSE(io::file_exists(dir + "/missing.txt"));
  ::unlink(file.c_str());
  ::rmdir(dir.c_str());
}

TEST_CASE("read_text_lines: LF and CR LF, trailing blanks removed, empty lines skipped, leading blanks kept") {
  const std::string p = "/tmp/gatedrccb_test_lines.txt";
  io::write_file_atomic(p, std::string("a\r\n\n b \t\r\nc\t\n\r\n   \nlast"), "test");
  const auto l = io::read_text_lines(p);
  REQUIRE(l.size() == 4);
  CHECK(l[0] == "a");
  CHECK(l[1] == " b");
  CHECK(l[2] == "c");
  CHECK(l[3] == "last");  // no final newline
  io::write_file_atomic(p, std::string(""), "test");
  CHECK(io::read_text_lines(p).empty());
  ::unlink(p.c_str());
  CHECK_GR_ERROR(io::read_text_lines(p, "read_split"), "read_split:", "gatedrccb_test_lines.txt", "cannot open");
}
