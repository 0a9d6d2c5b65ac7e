"""What runs in the loop: the streaming filter and the bumpless switch between designs."""
