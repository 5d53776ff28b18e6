"""The coordinator node (/rearrange): open issue 6; until then it says so and exits."""

from rearrange_common.unavailable import exit_not_available


def main() -> None:
    exit_not_available("coordinator node (/rearrange)", 6)


if __name__ == "__main__":
    main()
