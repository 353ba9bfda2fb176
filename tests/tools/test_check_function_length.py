#!/usr/bin/env python3
"""Tests of tools/check_function_length.py on small C++ sources whose function lengths are known:
a body of LIMIT lines passes and one of LIMIT + 1 fails; braces in comments, strings, character
literals and preprocessor lines are not counted; a lambda or local struct counts as part of its
function; member functions, constructors with brace initializers, and functions inside namespaces
and class templates are found; initializers and enums are not functions. End to end, the script
exits 1 on a file with a long function and 0 on one without.
Run: python3 tests/tools/test_check_function_length.py (CTest: function_length_py).
"""

import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent.parent
SCRIPT = REPO / "tools" / "check_function_length.py"
sys.path.insert(0, str(REPO / "tools"))
from check_function_length import long_functions  # noqa: E402


def body(lines, filler="  x += 1;"):
    """A function body of exactly `lines` lines, braces included."""
    return "{\n" + "\n".join([filler] * (lines - 2)) + "\n}\n"


def lengths(source, limit=0):
    """Each function over `limit` lines: its name and length."""
    return {name: length for name, _, length in long_functions(source, limit)}


CLASS_TEMPLATE = """namespace dem {
template <int Dim>
class A : public B<Dim> {
 public:
  A(int a) : a_(a), b_{a, 2} {
    run();
  }
  int m() const noexcept { return a_; }
  enum Kind : int { one, two };
 private:
  int a_;
  int b_[2];
};
constexpr int k_table[] = {1, 2, 3};
template <int Dim>
auto A<Dim>::run() -> std::size_t {
  return 1'000 + (x ? '}' : 0);
}
}  // namespace dem
"""


class FunctionLength(unittest.TestCase):
    def test_the_limit_is_inclusive(self):
        self.assertEqual(lengths("void f(int x) " + body(80), 80), {})
        self.assertEqual(lengths("void f(int x) " + body(81), 80), {"f": 81})

    def test_braces_in_comments_strings_and_characters_are_not_counted(self):
        self.assertEqual(lengths("int f() " + body(10, '  s = "}}}"; c = \'{\'; /* { */ // }}')), {"f": 10})

    def test_braces_on_preprocessor_lines_are_not_counted(self):
        self.assertEqual(lengths("#define OPEN {\nint f() " + body(5) + "#if 0\n}\n#endif\n"), {"f": 5})

    def test_a_lambda_and_a_local_struct_are_part_of_their_function(self):
        source = ("int f() {\n  auto g = [&](int a) {\n    return a;\n  };\n"
                  "  struct S { int m() { return 1; } };\n  return g(1);\n}\n")
        self.assertEqual(lengths(source), {"f": 7})

    def test_members_constructors_and_qualified_definitions_are_found(self):
        # Enums and initializers are not functions; 1'000 is a number, not a character literal.
        self.assertEqual(lengths(CLASS_TEMPLATE), {"A": 3, "m": 1, "A<Dim>::run": 3})

    def test_the_script_exits_1_naming_a_long_function_and_0_without(self):
        with tempfile.TemporaryDirectory() as scratch:
            long_file, short_file = Path(scratch) / "long.cpp", Path(scratch) / "short.cpp"
            long_file.write_text("namespace dem {\nvoid long_one() " + body(81) + "}\n")
            short_file.write_text("namespace dem {\nvoid short_one() " + body(80) + "}\n")
            run = subprocess.run([sys.executable, SCRIPT, long_file], capture_output=True, text=True)
            self.assertEqual(run.returncode, 1)
            self.assertIn("long_one is 81 lines", run.stdout)
            run = subprocess.run([sys.executable, SCRIPT, short_file], capture_output=True, text=True)
            self.assertEqual(run.returncode, 0)


if __name__ == "__main__":
    unittest.main()
