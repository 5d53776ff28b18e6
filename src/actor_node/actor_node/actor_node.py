"""The actor node. Its core is the open issue 7; until then it says so and exits."""

from rearrange_common.unavailable import exit_not_available


def main() -> None:
    exit_not_available("actor node", 7)


if __name__ == "__main__":
    main()
