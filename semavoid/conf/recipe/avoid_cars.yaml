# @package _global_
# The same method on another class: DeDoDe-L avoiding COCO cars, buses and trucks.
defaults:
  - misanthrope_dedode

task_name: avoid_cars
data:
  avoid: [car, bus, truck]
