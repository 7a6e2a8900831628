from otpviz.cli import app

app(prog_name="otpviz")
