# The subjects of the paper's Table I. Body mass in kg.
subject1: {age: 25, sex: male, body_mass: 67.5}
subject2: {age: 23, sex: male, body_mass: 62.1}
subject3: {age: 24, sex: female, body_mass: 46.2}
